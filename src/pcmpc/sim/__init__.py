"""Simulation layer: worlds (``worlds/``, one loader per file format), 2D lidar, plants
(``plants/``, one per module), closed-loop runner, scenarios, metrics, and the many-world
benchmark (``batch/``, split by role).

Depends on the core (controller, config, cloud); the core never imports this package, and
this package never imports the figures (``pcmpc.plots``) or the command line (``pcmpc.cli``).
"""
