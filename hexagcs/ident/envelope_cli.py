"""The ``hexagcs envelope`` sub-command: the rate plant across a campaign's operating
points, and what the autopilot can use from it."""

from __future__ import annotations

import argparse
import sys

from hexagcs import jsontext
from hexagcs.errors import HexaError, UsageError


def _targets() -> tuple[str, ...]:
    """The profile keys ``--for`` takes."""
    from hexagcs.autopilots import PROFILES

    return tuple(p.key for p in PROFILES)


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``envelope`` sub-command to the main parser's sub-parsers."""
    p = subparsers.add_parser(
        "envelope",
        help="the rate plant across a campaign's operating points; thrust curve, schedule",
        description="Identify each operating point of a campaign ([mission.points]) as a "
        "P1DI process model, report how each axis's plant gain, bandwidth and delay move "
        "across them (with the simulator's truth where the campaign has it), and fit from "
        "the gains what the autopilot can use: hexa-sitl's gain schedule ATC_GS_*, "
        "ArduCopter's MOT_THST_EXPO, MOT_SPIN_MIN and MOT_BAT_VOLT_MAX/MIN, PX4's THR_MDL_FAC.",
    )
    p.add_argument("campaign", metavar="DIR", help="campaign directory")
    p.add_argument("--axes", default="roll,pitch", help="axes to identify (default roll,pitch)")
    p.add_argument("--band", default="0.4:3", metavar="LO:HI",
                   help="band the plants are fitted and compared over, Hz (default 0.4:3)")  # fmt: skip
    p.add_argument("--out", metavar="FILE.param",
                   help="also write the advised parameters as a .param file (params upload FILE)")  # fmt: skip
    p.add_argument("--for", dest="target", choices=_targets(),
                   help="the autopilot to advise (default: the campaign's)")  # fmt: skip
    p.set_defaults(func=run)
    return p


def _band(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise UsageError(f"--band takes LO:HI in Hz, not {text!r}") from None
    if not 0 < lo < hi:
        raise UsageError(f"--band: need 0 < LO < HI, got {text}")
    return lo, hi


def build(directory: str, axes: tuple[str, ...], band: tuple[float, float], target: str | None):
    """The envelope document: the report, the points fitted and the autopilot's advice."""
    from hexagcs.autopilots import manifest_profile, profile_by_key
    from hexagcs.ident.envelope_data import envelope_report, read_points
    from hexagcs.tune.envelope_advice import points_from_report

    records, doc = read_points(directory, axes)
    report = envelope_report(records, band)
    profile = profile_by_key(target) if target else manifest_profile(doc)
    points = points_from_report(report, axes)
    missing = sorted(set(report["points"]) - {p.name for p in points})
    advise = profile.envelope_advice
    try:
        advice = advise({"points": points, "reference": report["reference"]}) if advise else None
    except HexaError as exc:  # too few points for the fit: the report stands without it
        advice = {"params": {}, "notes": [f"no fit: {exc}"]}
    if advice is None:
        advice = {"params": {}, "notes": [f"{profile.name}: no thrust model known to hexagcs"]}
    if missing:
        advice.setdefault("notes", []).append(
            f"left out of the fit (no throttle or battery in the log): {', '.join(missing)}"
        )
    return {
        "campaign": str(directory),
        "autopilot": profile.key,
        "band_hz": list(band),
        **report,
        "fitted_points": [p.__dict__ for p in points],
        "advice": advice,
    }


def _text(out: dict) -> str:
    lines = [f"envelope of {out['campaign']} (reference point: {out['reference']})"]
    for name, p in out["points"].items():
        thr = "?" if p["throttle"] is None else f"{100 * p['throttle']:.0f} %"
        bat = "?" if p["battery_v"] is None else f"{p['battery_v']:.2f} V"
        tilt = "" if p.get("tilt_deg") is None else f", tilt {p['tilt_deg']:.1f}°"
        lines.append(f"  {name}: throttle {thr}, battery {bat}{tilt}")
        for ax, row in p["axes"].items():
            i, t = row["identified"], row.get("truth")
            truth = (
                f"  (truth {t['gain']:.4g}, {t['hf_gain']:.4g}, {t['bandwidth_hz']:.3g} Hz, "
                f"{1e3 * t['delay_s']:.1f} ms)"
                if t
                else ""
            )
            lines.append(
                f"    {ax}: gain {i['gain']:.4g}, above the motors {i['hf_gain']:.4g}, "
                f"bandwidth {i['bandwidth_hz']:.3g} Hz, "
                f"delay {1e3 * i['delay_s']:.1f} ms{truth}"
            )
    for ax, figs in out["changes"].items():
        for fig, by_point in figs.items():
            parts = []
            for name, c in by_point.items():
                if name == out["reference"]:
                    continue
                tr = f" (truth {100 * c['truth']:+.0f} %)" if "truth" in c else ""
                parts.append(f"{name} {100 * c['identified']:+.0f} %{tr}")
            lines.append(f"  {ax} {fig} vs {out['reference']}: " + ", ".join(parts))
    adv = out["advice"]
    lines.append(f"for {out['autopilot']}:")
    lines += [f"  {k} = {v:g}" for k, v in adv.get("params", {}).items()]
    lines += [f"  note: {n}" for n in adv.get("notes", [])]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    axes = tuple(a for a in args.axes.split(",") if a)
    bad = [a for a in axes if a not in ("roll", "pitch", "yaw")]
    if bad or not axes:
        raise UsageError(f"--axes: roll, pitch or yaw, not {args.axes!r}")
    out = build(args.campaign, axes, _band(args.band), args.target)
    if args.out:
        from hexagcs import paramfile

        notes = [
            f"hexagcs envelope {args.campaign} for {out['autopilot']}",
            *out["advice"]["notes"],
        ]
        paramfile.save(args.out, out["advice"]["params"], notes)
    if args.json:
        print(jsontext.dumps(out))
    else:
        print(_text(out))
    sys.stdout.flush()
    return 0
