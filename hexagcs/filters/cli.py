"""``hexagcs filters LOG``: gyro spectra, motor harmonics and fixed resonances from a flight
log, the current filters' effect on each peak, a re-filtered prediction and a recommended
notch and low-passes with their phase lag at the crossover. See docs/filters.md.

Exit 0 with a report; 5 (file or format error) when the log cannot be read or holds no gyro
data fast enough to analyse, with the parameters to set named.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hexagcs import jsontext
from hexagcs.errors import UsageError


def run(args: argparse.Namespace) -> int:
    from hexagcs.filters import report as rep

    if not args.crossover > 0:
        raise UsageError("--crossover must be a positive frequency in Hz")
    if args.bins < 1:
        raise UsageError("--bins must be at least 1")
    report, work = rep.analyse(args.log, args.crossover, args.axis, args.bins)
    if args.plots is not None:
        report["figures"] = rep.plots(report, work, args.plots)
    if args.json:
        print(jsontext.dumps(report))
    else:
        print(rep.text(report))
        if args.plots is not None:
            print(f"figures in {args.plots}: " + ", ".join(report["figures"]))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("filters", help="gyro spectra of a log and the notch and low-passes against them",
                       description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("log", type=Path, help="ArduPilot .bin or PX4 .ulg")
    p.add_argument("--crossover", type=float, default=10.0, metavar="HZ",
                   help="rate-loop crossover the phase lag is given at (default 10 Hz)")  # fmt: skip
    p.add_argument("--axis", choices=("roll", "pitch", "yaw"), default="roll",
                   help="the axis whose rate-PID filters are read (default roll)")  # fmt: skip
    p.add_argument("--bins", type=int, default=6, help="throttle bins (default 6)")
    p.add_argument(
        "--plots", type=Path, metavar="DIR", help="write spectrum.png and spectrogram.png here"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)
