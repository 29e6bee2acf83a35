"""hexagcs: the ground station. Link and vehicle API, parameters, RC, logs, campaigns,
identification, tuning, terminal UI and command line."""

__version__ = "0.1.0"
