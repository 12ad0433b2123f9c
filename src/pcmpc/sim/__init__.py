"""Simulation layer: worlds (``worlds/``, one loader per file format, moving obstacles and
walker generators), 2D lidar (presets, mount pose), plants (``plants/``, one per module),
the closed-loop runner with its sensor timing (``timing``), odometry errors (``odometry``)
and ground-truth coverage check (``coverage``), scenarios, metrics, and the many-world
benchmark (``batch/``, split by role). See docs/simulation.md.

Depends on the core (controller, config, cloud); the core never imports this package, and
this package never imports the figures (``pcmpc.plots``) or the command line (``pcmpc.cli``).
"""
