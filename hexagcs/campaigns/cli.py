"""``hexagcs campaign``: validate and fly identification missions."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path
from typing import Any

from hexagcs import jsontext
from hexagcs.campaigns import manoeuvres as mv
from hexagcs.campaigns.mission import check_params, check_params_sitl, load_mission
from hexagcs.campaigns.runner import Options, Progress, run_campaign
from hexagcs.errors import EXIT_INCOMPLETE, EXIT_OK, UsageError


def _speedup(text: str) -> float | str:
    if text == "max":
        return "max"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("speedup must be a number or 'max'") from None
    if v <= 0:
        raise argparse.ArgumentTypeError("speedup must be positive")
    return v


class Printer:
    """One status line, rewritten on a terminal; a line per phase otherwise."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last_phase = ""
        self.last_len = 0

    def __call__(self, p: Progress) -> None:
        if self.quiet:
            return
        if p.phase == "manoeuvre":
            text = (
                f"{p.manoeuvre}: {p.done_s:6.1f}/{p.total_s:.0f} s, {p.left_s:5.1f} s left | "
                f"{p.mode} alt {p.altitude:5.1f} m roll {p.roll_deg:+6.1f}° "
                f"pitch {p.pitch_deg:+6.1f}° drift {p.drift_m:4.1f} m"
            )
        else:
            text = (
                f"{p.phase} | {p.mode} {'armed' if p.armed else 'disarmed'} alt {p.altitude:5.1f} m"
            )
        key = p.phase + p.manoeuvre
        if self.tty:
            pad = max(self.last_len - len(text), 0)
            print("\r" + text + " " * pad, end="", file=sys.stderr, flush=True)
            self.last_len = len(text)
            if key != self.last_phase and self.last_phase:
                pass
        elif key != self.last_phase:
            print(text, file=sys.stderr, flush=True)
        self.last_phase = key

    def close(self) -> None:
        if self.tty and not self.quiet and self.last_len:
            print(file=sys.stderr)


def _check_against_vehicle(mission, address: str) -> tuple[str, dict[str, float], Any]:
    """Hold the mission to the vehicle at ``address``: its parameters' names (exit 5,
    file:line), then what it cannot fly (RefusedError listing each problem). Returns the
    vehicle's label, parameters and profile."""
    from hexagcs.campaigns.limits import vehicle_problems
    from hexagcs.errors import RefusedError
    from hexagcs.vehicle import run_sync

    async def check(v) -> tuple[str, dict[str, float], list[str], Any]:
        params = await v.param.fetch_all()
        return v.profile.label, params, vehicle_problems(mission, v.profile, params), v.profile

    label, params, problems, profile = run_sync(check, address, timeout=15.0)
    check_params(mission, dict.fromkeys(params), "the vehicle")
    if problems:
        raise RefusedError(f"{label} cannot fly {mission.source}: " + "; ".join(problems))
    return label, params, profile


def _linearity(mission, params: dict | None, profile: Any = None) -> list:
    """The amplitude checks of ``hexagcs.campaigns.linearity`` for hexa-sitl's parameters
    (with ``params`` None: the defaults of the local vehicle hexagcs starts without
    ``--connect``; else the connected one's and its ``profile``), [] for another autopilot."""
    from hexagcs.autopilots import local_vehicle
    from hexagcs.campaigns.linearity import check_amplitudes
    from hexagcs.errors import HexaError

    if params is None:
        from sitl.params import defaults

        params, profile = defaults(), local_vehicle()
    elif "SCHED_LOOP_HZ" not in params or "ATC_RAT_RLL_MU" not in params:
        return []  # not hexa-sitl: its controller is not modelled here
    try:
        return check_amplitudes(mission, params, profile)
    except HexaError:
        return []


def run(args: argparse.Namespace) -> int:
    if args.campaign_cmd == "check":
        m = load_mission(args.mission)
        params = profile = None
        if getattr(args, "connect", None):
            _, params, profile = _check_against_vehicle(m, args.connect)
        else:
            check_params_sitl(m)
        linear = _linearity(m, params, profile)
        if args.json:
            print(
                jsontext.dumps(
                    {
                        "mission": m.name,
                        "path": m.path,
                        "flight_s": m.flight_s,
                        "manoeuvres": [x.name for x in m.manoeuvres],
                        "linearity": [c.as_dict() for c in linear],
                    }
                )
            )
        else:
            print(
                f"{m.source}: mission {m.name!r}, {m.path} path, {len(m.manoeuvres)} "
                f"manoeuvres, {m.flight_s:.0f} s of excitation and gaps"
            )
            for man in m.manoeuvres:
                print("  " + mv.describe(man))
            for c in linear:
                print(("  " if c.ok else "warning: ") + c.text(),
                      file=sys.stdout if c.ok else sys.stderr)  # fmt: skip
        return 0
    if args.out is None:
        raise UsageError("campaign run needs --out DIR")
    mission = load_mission(args.mission)
    if args.connect is None:
        check_params_sitl(mission)  # the local vehicle; a connected one is checked at pre-flight
    printer = Printer(args.quiet or args.json)
    opts = Options(
        address=args.connect,
        speedup=args.speedup,
        resume=args.resume,
        path=args.path,
        stop_after=args.stop_after,
        progress=printer,
        seed=args.seed,
    )
    try:
        result = asyncio.run(run_campaign(mission, Path(args.out), opts))
    finally:
        printer.close()
    man = result.manifest
    summary = {
        "status": man["status"],
        "out": str(result.out_dir),
        "wall_s": result.wall_s,
        "sim_s": result.sim_s,
        "done": man["done"],
        "drift_m": max((f.get("drift_m", 0.0) for f in man["flights"]), default=0.0),
        "datasets": [d["manoeuvre"] for d in result.datasets],
        "warnings": man.get("warnings", []) + man.get("events", []),
    }
    if args.json:
        print(jsontext.dumps(summary))
    else:
        print(
            f"campaign {mission.name}: {man['status']} in {result.wall_s:.1f} s "
            f"({result.sim_s:.0f} s of flight), drift {summary['drift_m']:.1f} m; "
            f"{len(result.datasets)} datasets in {result.out_dir}/datasets"
        )
        if man.get("reason"):
            print(f"  {man['reason']}")
        for w in summary["warnings"]:
            print(f"warning: {w}", file=sys.stderr)
    return EXIT_OK if man["status"] == "complete" else EXIT_INCOMPLETE


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign", help="validate and fly identification missions", description=__doc__
    )
    csub = p.add_subparsers(dest="campaign_cmd", metavar="ACTION", required=True)
    chk = csub.add_parser(
        "check", help="validate a mission file (and, with --connect, against that vehicle)"
    )
    chk.add_argument("mission", metavar="MISSION")
    chk.add_argument(
        "--connect",
        metavar="ADDR",
        default=argparse.SUPPRESS,
        help="also check it against the limits of the vehicle there",
    )
    r = csub.add_parser("run", help="fly a mission and cut its datasets")
    r.add_argument("mission", metavar="MISSION")
    r.add_argument("--out", metavar="DIR", help="campaign directory (manifest, logs, datasets)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted campaign")
    r.add_argument(
        "--speedup",
        type=_speedup,
        default="max",
        help="local SITL speed: a factor or 'max' (default)",
    )
    r.add_argument("--path", choices=("onboard", "pilot"), help="override the mission's path")
    r.add_argument("--seed", type=int, help="seed of the local SITL (default: the mission's)")
    r.add_argument(
        "--stop-after",
        type=int,
        metavar="N",
        help="stop after N manoeuvres, as an interrupted campaign would",
    )
    r.add_argument("--quiet", action="store_true", help="no progress on stderr")
    for q in (chk, r):
        q.add_argument("--json", action="store_true", default=argparse.SUPPRESS)
    p.set_defaults(func=run)
