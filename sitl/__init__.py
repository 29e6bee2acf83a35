"""sitl: the simulated vehicle. Physics, sensors, flight software, onboard log and MAVLink link.

This package never imports :mod:`hexagcs`.
"""

__version__ = "0.1.0"
