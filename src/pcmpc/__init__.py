"""pcmpc: point-cloud NMPC backup controller (PANOC inside a penalty method)."""

__version__ = "0.1.0"
