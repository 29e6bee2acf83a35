"""PX4 (its multicopter firmware), on a real vehicle or in its SITL: the profile
(:class:`PX4`), its flight modes (:mod:`.modes`), its failsafes while a ground station
flies it (:mod:`.failsafe`) and its gyro filters with where its ULog keeps the gyro
(:mod:`.filters`)."""

from hexagcs.autopilots.px4.profile import PX4

__all__ = ["PX4"]
