"""Simulation layer: worlds, 2D lidar, plants, closed-loop runner, scenarios, metrics.

Depends on the core (controller, config, cloud); the core never imports this package.
"""
