"""How an autopilot's rate loop is flown, for the design and its checks: :class:`LoopModel`
(one per autopilot, its ``key`` the profile's ``loop_model``), and the dominant-pole grids
the designs try.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from hexagcs.errors import UnsupportedError

if TYPE_CHECKING:
    from hexagcs.tune.controllers.base import RateController
    from hexagcs.tune.plant import Plant


#: Dominant pole magnitudes (rad/s) the design tries, fastest first, for a loop at about
#: 60 Hz (hexa-sitl's).
OMEGA_GRID = (12.0, 10.0, 8.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.5, 1.0)
# ArduPilot's and PX4's rate loops run at 400 Hz: a loop can be several times faster than
# hexa-sitl's 60 Hz allows; the slow end stays for plants that need it.
# Steps of about a tenth near the top: on ArduCopter SITL models the margin as flown
# fell from 50° to 45° between 36 and 40 rad/s.
FAST_OMEGA_GRID = (60.0, 48.0, 44.0, 40.0, 36.0, 32.0, 28.0, 24.0, 20.0, 16.0, *OMEGA_GRID)


class LoopModel(ABC):
    """An autopilot's onboard rate loop as hexagcs models it: the discrete controller form,
    its filters, loop rate, output limit and target shaping. Tuning
    (:mod:`hexagcs.tune.pipeline`), the indirect closed-loop identification
    (:mod:`hexagcs.ident.closedloop`) and the log's flown-gain replay
    (:mod:`hexagcs.tune.flown`) all ask this one object.

    Attributes
    ----------
    key : str
        The profile key of its autopilot (``"hexa_sitl"``, ``"arducopter"``, ``"px4"``).
    cli_name : str
        How ``hexagcs tune --autopilot`` names it.
    rate_hz, out_max : float
        The loop rate (Hz) and the output limit it flies by default.
    output_unit : str
        Unit of the output limit as shown to people (" %" or "").
    omega_grid : tuple of float
        Dominant pole magnitudes (rad/s) the design tries, fastest first.
    kp_steps : tuple of float
        KP the design tries along each pole pair's root locus, as multiples of the
        smallest that keeps the −mα rule.
    min_plant_poles : int
        Poles a plant model needs to compete among the models that fit alike.
    log_kind : str
        The kind of flight log it writes (``FlightLog.kind``: "dataflash", "ulog"), "" for
        none hexagcs reads its flown gains from.
    """

    key: ClassVar[str] = ""
    cli_name: ClassVar[str] = ""
    rate_hz: ClassVar[float] = 60.0
    out_max: ClassVar[float] = 1.0
    output_unit: ClassVar[str] = ""
    omega_grid: ClassVar[tuple[float, ...]] = OMEGA_GRID
    #: KP tried on the root locus of each pole pair, as multiples of the smallest KP that
    #: keeps the other poles left of −mα (§6.1): every one of them keeps λ and the rule, and
    #: the design flies the smallest whose loop as flown keeps the phase margin
    #: (:func:`hexagcs.tune.design.grid_designs`). ``(1.0,)``: the smallest KP, as the
    #: thesis read it off the root locus.
    kp_steps: ClassVar[tuple[float, ...]] = (1.0,)
    #: Poles a model of the vehicle's rate plant needs before its design may compete with
    #: the other models that fit alike (:func:`hexagcs.tune.pipeline.tune_from_models`):
    #: a model with fewer leaves out a lag the loop crosses over on. 0: any model.
    min_plant_poles: ClassVar[int] = 0
    log_kind: ClassVar[str] = ""
    #: Settings of its controller that ``hexagcs tune`` takes from options of its own
    #: (``dgyro_cutoff_hz``: ``--dgyro``), beside the gains and the AC_PID-style filters.
    tune_options: ClassVar[tuple[str, ...]] = ()
    #: QGroundControl parameter-file header its gains files are written with; None: the
    #: ``NAME,VALUE`` .param file ArduPilot and hexa-sitl read.
    gains_header: ClassVar[Mapping[str, str] | None] = None

    def default_imax(self, axis: str) -> float | None:
        """The integrator limit its controller flies by default, where the checks need it
        (None: the controller's own default)."""
        return None

    @abstractmethod
    def controller(
        self, kp: float, ki: float, kd: float, axis: str, **options: Any
    ) -> RateController:
        """The discrete controller it flies for the continuous gains KP, KI, KD
        (``options`` as :func:`hexagcs.autopilots.loops.controller_for` takes them; those
        it has no such setting for are ignored)."""

    def loop_controller(self, kp: float, ki: float, kd: float, loop: Any) -> RateController:
        """The default controller of ``loop`` (:class:`hexagcs.tune.checks.OnboardLoop`):
        its controller for KP, KI, KD with nothing but what ``loop`` says, where a design
        comes without a controller of the vehicle's own settings. Only a model whose loop
        settings are all its controller has one (hexa-sitl's PID)."""
        raise UnsupportedError(
            f"{self.cli_name}'s controller flies with the vehicle's own settings, which "
            "this design came without: build it with design_controller"
        )

    def grid_controllers(
        self, d: Any, axis: str, loop: Any, choices: list[dict[str, float]]
    ) -> Iterator[RateController | None]:
        """The controllers that fly design ``d`` with gains the vehicle accepts, one per
        setting in ``choices`` (None where the default controller of ``loop`` flies it,
        :meth:`loop_controller`)."""
        for chosen in choices:
            ctl = self.controller(
                d.kp, d.ki, d.kd, axis, rate_hz=loop.rate_hz, out_max=loop.out_max, **chosen
            )
            if not ctl.refusals(axis):
                yield ctl

    def design_controller(
        self, axis: str, loop: Any, settings: Mapping[str, float]
    ) -> Callable[[Any], RateController] | None:
        """How a design at a pole pair asked for is flown: its controller with the
        vehicle's own settings (None: the default controller of ``loop``)."""
        chosen = self.settings_choices(settings, loop.rate_hz, axis)[0]

        def build(d: Any) -> RateController:
            return self.controller(
                d.kp, d.ki, d.kd, axis, rate_hz=loop.rate_hz, out_max=loop.out_max, **chosen
            )

        return build

    def design_plant(self, plant: Plant, axis: str, flte_hz: float | None = None) -> Plant:
        """The plant the continuous design should see behind its controller (the
        identified one unless the controller adds to it)."""
        return plant

    def settings_choices(
        self, settings: Mapping[str, float], rate_hz: float, axis: str
    ) -> list[dict[str, float]]:
        """The controller settings a design may fly, the vehicle's own first."""
        return [dict(settings)]

    def setting_changes(
        self, settings: Mapping[str, float], params: Mapping[str, float], axis: str
    ) -> list[str]:
        """One line per filter setting of the vehicle (``settings``, as
        :meth:`settings_choices` takes them) that the design's parameters ``params`` change,
        with why (none: the design keeps them all)."""
        return []

    def target_shaping(self, axis: str, plant: Plant) -> tuple[dict[str, float], list[str]]:
        """Parameters that shape its rate targets for ``plant``, and notes on the choice
        (none: the rate loop takes the target as it comes)."""
        return {}, []

    def controller_line(self, loop: Any, ctl: RateController | None) -> str:
        """One line for people on how the checks flew the design."""
        return f"checked at {loop.rate_hz:g} Hz, output limit {loop.out_max:g}"

    def flown_controller(self, params: Mapping[str, float], axis: str) -> RateController:
        """The controller the vehicle flew with the logged parameters ``params``."""
        raise UnsupportedError(f"hexagcs does not replay {self.cli_name}'s logged gains")

    def flown_pid(self, params: Mapping[str, float], axis: str) -> tuple[float, float, float]:
        """The continuous KP, KI, KD (chapter 6's, the design's units) of the gains in
        ``params`` (the vehicle's defaults where missing)."""
        raise UnsupportedError(f"hexagcs does not read {self.cli_name}'s gains back")

    def rate_signals(self, axis: str) -> tuple[tuple[str, str], tuple[str, str]]:
        """(topic, field) of the logged rate target and measured rate of ``axis``."""
        raise UnsupportedError(f"hexagcs does not read {self.cli_name}'s logged rates")

    def verification_step(
        self,
        plant: Plant,
        controller: RateController,
        params: Mapping[str, float],
        axis: str,
        rate: float,
        step_s: float,
    ) -> dict[str, NDArray[np.float64]]:
        """A verification rate step of ``rate`` rad/s held ``step_s`` seconds, flown by
        ``controller`` against ``plant`` from rest as the vehicle flies it (``params``:
        its parameters with the new gains): the record ``t``, ``y`` (rate) and ``ref``
        (the rate loop's target) at the loop rate, as the verification reads its log.
        Here the step goes to the rate loop as it is (a System ID rate step); an
        autopilot whose verification flies the sticks through a mode that shapes them
        models that mode."""
        from hexagcs.tune.controllers.base import simulate_target

        ts = controller.ts
        before, after = 0.1, 0.5
        n = int(round((before + step_s + after) / ts)) + 1
        t = np.arange(n) * ts
        ref = np.where((t >= before) & (t < before + step_s), rate, 0.0)
        t_fine, y_fine, _ = simulate_target(
            plant, controller, lambda k, _y: float(ref[min(k, n - 1)]), t[-1]
        )
        return {"t": t, "y": np.interp(t, t_fine, y_fine), "ref": ref}

    def known_loop(self, params: Mapping[str, float], axis: str, injection: str) -> Any:
        """The onboard controller around the plant as the indirect closed-loop
        identification needs it (:class:`hexagcs.ident.closedloop.KnownLoop`), None where
        it is not modelled."""
        return None


def logged_param(params: Mapping[str, float], name: str, default: float) -> float:
    """``params[name]`` as a log recorded it, ``default`` where it is missing or not finite."""
    v = params.get(name)
    return float(default if v is None or not math.isfinite(v) else v)
