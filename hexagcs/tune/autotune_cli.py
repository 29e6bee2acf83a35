"""``hexagcs autotune`` and ``hexagcs verify``."""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from pathlib import Path

from hexagcs import jsontext, qgcparams
from hexagcs.campaigns.cli import Printer
from hexagcs.campaigns.mission import load_mission
from hexagcs.errors import UsageError
from hexagcs.tune.advice import doublet_text
from hexagcs.tune.autotune import autotune, upload_and_verify, verify
from hexagcs.tune.setpoint import weights_line
from hexagcs.uploads import refuse_partial_upload


def run_autotune(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    if args.out is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{mission.name}-{stamp}"
    else:
        out = Path(args.out)
    if (out / "autotune.json").exists():
        raise UsageError(
            f"{out} already holds an autotune result (nothing to resume); choose another --out"
        )
    if args.resume and not (out / "campaign" / "manifest.json").exists():
        raise UsageError(f"{out}: no autotune to resume (no campaign there); run without --resume")
    printer = Printer(args.quiet or args.json)
    try:
        summary = asyncio.run(
            autotune(
                mission,
                out,
                address=args.connect,
                progress=printer,
                robust_samples=args.robust_samples,
                resume=args.resume,
                filters=args.filters,
            )
        )
    finally:
        printer.close()
    if args.json:
        print(jsontext.dumps(summary))
        return 0
    print(f"autotune {mission.name}: {summary['timings']['wall_s']:.1f} s; report {out}/report.md")
    for w in summary.get("campaign_warnings", []):
        print(f"warning: campaign: {w}", file=sys.stderr)
    filt = summary.get("filters")
    if filt is not None:
        if "error" in filt:
            print(f"warning: {filt['error']}", file=sys.stderr)
        for line in (filt.get("design") or {}).get("lines", []):
            print(f"  filters: {line}")
        from hexagcs.tune.autotune_report import verified_noise_lines

        for line in verified_noise_lines(filt):
            print(f"  filters: {line}")
    for ax, a in summary["axes"].items():
        v = a.get("verified") or {}
        # the designed step as the verification flies it where the tuner predicted it
        d = a.get("predicted") or a.get("designed") or {}
        print(
            f"  {ax:5s} KP {a['kp']:.4g} KI {a['ki']:.4g} KD {a['kd']:.4g} | designed "
            f"overshoot {d.get('overshoot_pct', float('nan')):.1f} %, verified "
            f"{v.get('overshoot_pct', float('nan')):.1f} %; "
            f"{doublet_text(v.get('doublet_design_fit_pct'))}"
            + f"\n        designed on {a.get('design_model') or '–'}: "
            + (a.get("design_vs_flight") or {}).get("verdict", "not verified")
            + (f"\n        {weights_line(a['setpoint'])}" if a.get("setpoint") else "")
            + ("".join(f"\n        note: {w}" for w in a.get("notes", [])))
            + ("".join(f"\n        warning: {w}" for w in a.get("warnings", [])))
        )
    return 0


def run_verify(args: argparse.Namespace) -> int:
    if args.connect is None:
        raise UsageError("verify needs --connect ADDR (the vehicle with the gains on it)")
    axes = [a.strip() for a in args.axes.split(",") if a.strip()]

    gains = qgcparams.load_values(args.gains) if args.gains else {}

    async def checked_verify():
        # Verifying a half-uploaded set would report on gains no design chose.
        await refuse_partial_upload(args.connect)
        if gains:
            # The gains before go to DIR/previous.param first and come back if the
            # verification fails (exit 10), as after autotune's upload.
            _, res = await upload_and_verify(args.connect, gains, Path(args.out), axes, {}, None)
            return res
        return await verify(args.connect, axes, Path(args.out))

    res = asyncio.run(checked_verify())
    if args.json:
        print(jsontext.dumps(res))
    else:
        for ax, m in res.items():
            print(
                f"{ax}: step rise {m.get('rise_s', float('nan')):.3f} s, overshoot "
                f"{m.get('overshoot_pct', float('nan')):.1f} %, settling "
                f"{m.get('settling_s', float('nan')):.2f} s; doublet peak "
                f"{m.get('doublet_peak_ratio', float('nan')):.2f} of the reference"
                + (
                    f" (step flown {m['step_flights']} times)"
                    if m.get("step_flights", 1) > 1
                    else ""
                )
            )
            if m.get("warning"):
                print(f"warning: {m['warning']}", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "autotune",
        help="campaign, identification, tuning, upload and verification in one go",
        description=__doc__,
    )
    p.add_argument("mission", metavar="MISSION")
    p.add_argument(
        "--out", metavar="DIR", help="result directory (default: runs/MISSION-YYYYmmdd-HHMMSS)"
    )
    p.add_argument("--quiet", action="store_true")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted autotune in --out: its campaign where it stopped, "
        "then identification, tuning, upload and a new verification flight",
    )
    p.add_argument(
        "--robust-samples",
        type=int,
        default=200,
        metavar="N",
        help="drawn vehicles the designs must hold on before upload (0: no robust check)",
    )
    p.add_argument(
        "--filters",
        action="store_true",
        help="log the gyro fast on the identification flight and design the gyro filters "
        "(notch, low-passes) with the gains; measure them on the verification flight",
    )
    p.set_defaults(func=run_autotune)
    v = sub.add_parser(
        "verify", help="fly a rate step and a rate doublet per axis with the gains on the vehicle"
    )
    v.add_argument("--axes", default="roll,pitch,yaw")
    v.add_argument("--out", required=True, metavar="DIR")
    v.add_argument(
        "--gains",
        metavar="FILE",
        help="upload these gains first (a .param or QGroundControl parameter file, e.g. "
        "from hexagcs tune --gains), their previous values kept in DIR/previous.param "
        "and put back if the verification fails (exit 10)",
    )
    v.set_defaults(func=run_verify)
