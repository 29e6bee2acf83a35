"""An autopilot's gyro and rate-PID filters as ``hexagcs filters`` models them.

Each autopilot's folder implements :class:`FilterModel` beside its loop model; its profile
hands it out (:meth:`hexagcs.autopilots.base.Profile.filter_model`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar


class FilterModel(ABC):
    """An autopilot's gyro and rate-PID filters as ``hexagcs filters`` models them: where its
    log keeps the gyro, which filters its parameters set up, at which rate each runs.

    :mod:`hexagcs.filters` keeps the digital filters' maths, the spectra, the analysis and
    the report, and asks this object for the rest (the profile of a log is found from the
    log's kind, :func:`hexagcs.autopilots.log_profile`, then :meth:`Profile.filter_model`).

    Attributes
    ----------
    name : str
        The firmware as the report names it (``"ArduPilot"``).
    sensor_rate_sources : tuple of str
        Gyro sources of its log sampled at the rate the filters run at: nothing folds in
        their spectra that the autopilot does not see, and a notch may be designed from them.
    error_filter : bool
        Its rate PID low-passes the rate error at the loop rate before P, I and D
        (first order; ``FilterSet.error_lpf_hz``).
    dterm_at_gyro_rate : bool
        Its D-term low-pass (``FilterSet.dterm_lpf_hz``) is second order at the gyro rate
        (True) or first order at the loop rate (False); on the D path either way.
    learned_hover_param : str
        Its parameter holding the hover throttle it learned in flight ("" for none): the
        hover spectrum is taken around it.
    """

    name: ClassVar[str] = ""
    sensor_rate_sources: ClassVar[tuple[str, ...]] = ()
    error_filter: ClassVar[bool] = False
    dterm_at_gyro_rate: ClassVar[bool] = False
    learned_hover_param: ClassVar[str] = ""
    #: Whether each axis's D term has a low-pass parameter of its own (ArduPilot's
    #: ``ATC_RAT_*_FLTD``) that the joint filter and gain design chooses per axis.
    dterm_filter: ClassVar[bool] = True
    #: What each of its filter parameters sets, as (part of the name, role) pairs, the
    #: first that matches deciding: "notch", "gyro" (the gyro low-pass), "dterm", "error".
    param_roles: ClassVar[tuple[tuple[str, str], ...]] = ()

    def param_role(self, name: str) -> str:
        """What the parameter ``name`` sets (:attr:`param_roles`); "" for another."""
        return next((role for part, role in self.param_roles if part in name), "")

    @abstractmethod
    def read_gyro(self, path: Any) -> Any:
        """Its log's gyro batches, throttle, rotor speed and parameters
        (:class:`hexagcs.filters.logdata.GyroLog`, warnings not yet added)."""

    @abstractmethod
    def from_params(self, params: Mapping[str, float], gyro_rate_hz: float, axis: str) -> Any:
        """The filters of one axis (:class:`hexagcs.filters.filterset.FilterSet`) from its
        parameters; a missing one takes its default and is named in ``notes``."""

    @abstractmethod
    def params(self, fset: Any) -> dict[str, float]:
        """The parameters that set the filters ``fset``."""

    @abstractmethod
    def notch_params(self, notch: Any) -> dict[str, float]:
        """The parameters that set a designed notch
        (:class:`hexagcs.filters.filterset.HarmonicNotch`) on it."""

    @abstractmethod
    def with_notch(self, fset: Any, notch: Any) -> Any:
        """``fset`` with the designed ``notch`` in place of its own (None: without one)."""

    @abstractmethod
    def filter_rate(self, params: Mapping[str, float], source: str, fs_log: float) -> float:
        """The rate (Hz) its gyro filters run at, for a log whose gyro ``source`` is logged
        at ``fs_log``."""

    def filter_rate_note(self, source: str) -> str:
        """What to say of :meth:`filter_rate`'s answer ("" when the log showed it)."""
        return ""

    @abstractmethod
    def fast_data_warning(self, found: str) -> str:
        """What to set for gyro data fast enough for spectra, after ``found`` (one line)."""

    def dropped_warning(self, dropped: int, source: str) -> str:
        """What ``dropped`` messages lost by the logger while ``source`` was logged did to
        it, and what to set instead (one line; empty when they cost the gyro nothing)."""
        return ""

    def no_pre_filter(self) -> str:
        """Why no post-filter prediction is made without pre-filter gyro, and how to log it."""
        return "the log has no pre-filter gyro"

    def enabling_params(
        self, new: Mapping[str, float], current: Mapping[str, float]
    ) -> dict[str, float]:
        """Of the filter parameters ``new``, those to set before the others because they make
        them visible (ArduPilot's ``INS_HNTCH_ENABLE``); ``current``: the vehicle's values."""
        return {}

    def reboot_params(self, before: Mapping[str, float], new: Mapping[str, float]) -> list[str]:
        """The parameters changed from ``before`` to ``new`` that take effect only after a
        reboot (ArduPilot allocates its notches at boot)."""
        return []

    def notch_throttle(self, params: Mapping[str, float]) -> float | None:
        """The throttle its throttle notch is referenced to (None where it has none): where
        the notch is placed when the log has no throttle."""
        return None
