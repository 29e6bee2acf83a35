"""What ``hexagcs robust`` checks: gains from a .param file or an autotune directory.

From a .param file every parameter the simulated vehicle declares is applied (a full
parameter dump brings its frame and limits along; a gains file just the gains). From an
autotune directory: the vehicle's parameters as the campaign recorded them, the tuned
``gains.param`` on top, and each axis's designed overshoot from ``autotune.json`` as the
reference the draws are held to.

The draws fly the simulated vehicle's flight software, so the gains must be for its rate
loop: the loop model of the profile the campaign's manifest recorded
(:func:`hexagcs.autopilots.manifest_profile`, ``Profile.loop_model``) must be the one the
simulated vehicle flies (:func:`simulated_loop`); gains another autopilot's controller
maps (ArduCopter's AC_PID, PX4's RateControl) are refused, whatever their names.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hexagcs.errors import FileFormatError, UsageError

if TYPE_CHECKING:
    from hexagcs.autopilots.base import LoopModel

#: Names of the parameters that are gains of hexa-sitl's attitude controller.
GAIN_PREFIXES = ("ATC_RAT_", "ATC_ANG_")


@dataclass
class GainsUnderTest:
    """Parameters to fly and what they were designed to do."""

    source: str
    params: dict[str, float]
    design_overshoot_pct: dict[str, float] = field(default_factory=dict)
    axes: tuple[str, ...] = ("roll", "pitch", "yaw")


def simulated_loop() -> LoopModel:
    """The rate loop the robust flights fly: the loop model of the simulated vehicle's
    profile (:func:`hexagcs.autopilots.local_vehicle`)."""
    from hexagcs.autopilots import local_vehicle

    model = local_vehicle().loop_model()
    assert model is not None  # the simulated vehicle's rate loop is modelled
    return model


def flies(model: LoopModel | None) -> bool:
    """True when the robust flights fly ``model``'s controller (the simulated vehicle's)."""
    return model is not None and model.key == simulated_loop().key


def flown_loop(model: LoopModel | None, source: str) -> LoopModel:
    """``model`` when the robust flights fly its controller, else a one-line UsageError
    naming ``source``."""
    if flies(model):
        return model
    sim = simulated_loop().cli_name
    whose = (
        f"{model.cli_name}'s rate loop"
        if model is not None
        else "a rate loop hexagcs has no model of"
    )
    raise UsageError(
        f"{source}: gains for {whose}: the robust check flies {sim}'s flight software only"
    )


def _vehicle_only(params: dict[str, float], source: str) -> dict[str, float]:
    """The parameters the simulated vehicle declares; others (a real autopilot's) refused."""
    known = set(_declarations())
    rate = [n for n in params if n.startswith("ATC_RAT_")]
    foreign = [n for n in rate if n not in known]
    if foreign:
        raise UsageError(
            f"{source}: {', '.join(sorted(foreign)[:4])} are not parameters of hexa-sitl's "
            "controller: the robust check flies hexa-sitl's flight software only"
        )
    return {n: v for n, v in params.items() if n in known}


def _declarations() -> dict:
    from sitl.params import registry

    return {p.name: p for p in registry()}


def _flyable(params: dict[str, float], source: str, gains=None) -> dict[str, float]:
    """``params`` when the simulated vehicle can fly them: each value within its
    declaration, at least one gain among them, and a vehicle that can hover; otherwise a
    one-line :class:`FileFormatError` naming the file, before any draw is flown.
    ``gains`` are the names the gains file itself gave (default: ``params``)."""
    from sitl.core import SimCore
    from sitl.headless import merged_params

    decl = _declarations()
    for name, value in params.items():
        why = decl[name].check(value)
        if why:
            raise FileFormatError(f"{source}: {why}")
    if not any(n.startswith(GAIN_PREFIXES) for n in (params if gains is None else gains)):
        raise FileFormatError(
            f"{source}: no gain in it (no {'*, '.join(GAIN_PREFIXES)}* parameter): the flights "
            "would be of hexa-sitl's default gains; give the tuned gains.param or an autotune "
            "directory"
        )
    try:
        SimCore(merged_params(params))
    except ValueError as exc:
        raise FileFormatError(f"{source}: the nominal vehicle {exc}") from None
    return params


def sim_params(params: dict[str, float]) -> dict[str, float] | None:
    """``params`` as the simulated vehicle's, or None when they belong to another flight
    software (rate-controller parameters the simulator does not have)."""
    try:
        return _vehicle_only(dict(params), "vehicle")
    except UsageError:
        return None


def load_gains(path: str | Path) -> GainsUnderTest:
    """A :class:`GainsUnderTest` from a .param file or an autotune output directory."""
    from hexagcs import paramfile

    path = Path(path)
    if path.is_dir():
        summary_path = path / "autotune.json"
        gains_path = path / "gains.param"
        if not summary_path.is_file() or not gains_path.is_file():
            raise FileFormatError(f"{path}: not an autotune directory (autotune.json, gains.param)")
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FileFormatError(f"{summary_path}: {exc}") from exc
        from hexagcs.autopilots import manifest_profile

        base: dict[str, float] = {}
        m: dict = {}
        manifest = path / "campaign" / "manifest.json"
        if manifest.is_file():
            try:
                m = json.loads(manifest.read_text(encoding="utf-8"))
                base = {k: float(v) for k, v in m.get("parameters", {}).items()}
            except (OSError, UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError):
                base = {}
        # the gains were mapped by the loop model of the campaign's autopilot
        flown_loop(manifest_profile(m).loop_model(), str(path))
        tuned = paramfile.load(gains_path)
        base.update(tuned)
        design = {}
        for ax, tu in (summary.get("axes") or {}).items():
            os_ = (tu.get("designed") or {}).get("overshoot_pct")
            if tu.get("params") and os_ is not None:
                design[ax] = float(os_)
        # The draws are judged on the axes the autotune designed; the others keep gains it
        # did not choose (their stability and peak attitude still count).
        axes = tuple(design) or ("roll", "pitch", "yaw")
        params = _flyable(_vehicle_only(base, str(path)), str(gains_path), tuned)
        return GainsUnderTest(str(path), params, design, axes)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file or directory")
    params = _flyable(_vehicle_only(paramfile.load(path), str(path)), str(path))
    return GainsUnderTest(str(path), params)
