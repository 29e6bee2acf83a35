"""``hexagcs robust``: do the gains hold on the vehicles the data cannot tell apart?

Draws vehicles around the nominal one (mass, inertia, arm length, kT/kQ, motor time
constant, ESC delay, sensor noise, wind; ``--vary`` or the default spread of
docs/robust.md), flies each headless with the gains through the compiled flight kernel
(a 20°/s rate step and a doublet per axis, then a hover in the draw's turbulence) and
judges them. Exit 0 when the gains hold, 1 when they do not.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from hexagcs import jsontext

EXIT_DOES_NOT_HOLD = 1


def check_gains(
    target,
    samples: int,
    vary: str | None,
    seed: int,
    scheduler=None,
    jobs: int | None = None,
    chunk: int | None = None,
    criteria=None,
    progress=None,
):
    """Fly the draws for a :class:`hexagcs.robust.gains.GainsUnderTest`; rows, summary."""
    from hexagcs.robust.executor import run_draws
    from hexagcs.robust.flight import FlightPlan
    from hexagcs.robust.spec import load_spec
    from hexagcs.robust.summary import Criteria, summarise

    items, text = load_spec(vary)
    criteria = criteria or Criteria(design_overshoot_pct=target.design_overshoot_pct)
    plan = FlightPlan()
    rows, stats = run_draws(
        target.params, items, seed, samples, plan, scheduler, jobs, chunk, progress
    )
    summary = summarise(rows, criteria, target.axes)
    summary.update(
        source=target.source,
        seed=seed,
        vary=text,
        axes=list(target.axes),
        flight_s=plan.duration_s,
        run=stats.as_dict(),
    )
    vary_arg = f" --vary {shlex.quote(vary)}" if vary else ""
    for w in summary["worst"]:
        w["refly"] = (
            f"hexagcs sim --draw {w['draw']} --gains {shlex.quote(target.source)}{vary_arg}"
        )
    return rows, summary


def run(args: argparse.Namespace) -> int:
    from hexagcs.robust import report
    from hexagcs.robust.executor import check_samples
    from hexagcs.robust.gains import load_gains
    from hexagcs.robust.summary import Criteria

    check_samples(args.samples)
    target = load_gains(args.gains)
    criteria = Criteria(
        min_share=args.min_share / 100.0,
        overshoot_margin_pts=args.overshoot_margin,
        abort_angle_deg=args.abort_angle,
        design_overshoot_pct=target.design_overshoot_pct,
    )

    def progress(done: int, n: int) -> None:
        if not args.json:
            print(f"\r  flown {done}/{n}", end="", file=sys.stderr, flush=True)

    rows, summary = check_gains(
        target, args.samples, args.vary, args.seed, args.scheduler, args.jobs, args.chunk,
        criteria, progress,
    )  # fmt: skip
    if not args.json:
        print(file=sys.stderr)
    out = Path(args.out) if args.out else None
    if out is not None:
        summary["report"] = str(report.write(out, rows, summary))
    if args.json:
        print(jsontext.dumps(summary))
    else:
        lo, hi = summary["failure_rate_ci"]
        r = summary["run"]
        print(
            f"hexagcs robust: {summary['flyable']} vehicles flown in {r['wall_s']:.1f} s "
            f"({r['executor']}, {r['workers']} workers, chunks of {r['chunk']})"
        )
        print(
            f"  {'HOLD' if summary['holds'] else 'DO NOT HOLD'}: {summary['pass_share'] * 100:.2f} % "
            f"passed (wanted {criteria.min_share * 100:g} %), failure rate "
            f"{summary['failure_rate'] * 100:.2f} % [{lo * 100:.2f}, {hi * 100:.2f}] "
            f"at {summary['confidence'] * 100:.0f} %, {summary['unstable']} unstable"
        )
        for w in summary["worst"][:3]:
            if w["why"]:
                print(f"  worst {w['draw']}: {'; '.join(w['why'])}  →  {w['refly']}")
        if out is not None:
            print(f"  report {summary['report']}")
    return 0 if summary["holds"] else EXIT_DOES_NOT_HOLD


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robust",
        help="Monte Carlo flights of gains over drawn vehicles",
        description=__doc__,
    )
    p.add_argument("gains", metavar="GAINS.param|AUTOTUNE_DIR")
    p.add_argument("--samples", type=int, default=300, help="vehicles to draw (default 300)")
    p.add_argument(
        "--vary",
        metavar="SPEC",
        help='what varies: "mass=±10%%; esc_delay=uniform(2ms,15ms)" or a TOML file '
        "with a [vary] table (default: docs/robust.md)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, e.g. tcp://HOST:8786")
    p.add_argument("--jobs", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--chunk", type=int, help="draws per task (default: sized to the run)")
    p.add_argument("--min-share", type=float, default=99.0, help="%% of draws that must pass")
    p.add_argument("--overshoot-margin", type=float, default=15.0, help="points over the design")
    p.add_argument("--abort-angle", type=float, default=60.0, help="peak attitude bound, deg")
    p.add_argument("--out", metavar="DIR", help="write draws, summary, histograms and report")
    p.set_defaults(func=run)
