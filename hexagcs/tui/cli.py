"""``hexagcs fly``: the terminal UI."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fly`` sub-command."""
    p = subparsers.add_parser(
        "fly",
        help="fly and tune in a terminal UI (a local SITL unless --connect)",
        description="Terminal ground station: instruments, keyboard flying, parameters, "
        "logs and campaigns. Without --connect a local hexa-sitl is started.",
    )
    # SUPPRESS keeps the top-level --connect when the option is given before "fly".
    p.add_argument(
        "--connect",
        metavar="ADDR",
        default=argparse.SUPPRESS,
        help="vehicle address (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT)",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        help="simulation speed of the local hexa-sitl (default 1 = real time)",
    )
    p.add_argument(
        "--missions",
        metavar="DIR",
        default="missions",
        help="directory of campaign missions (*.toml; default ./missions)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the UI until the pilot quits."""
    from hexagcs.tui.app import HexaApp

    app = HexaApp(
        getattr(args, "connect", None),
        speedup=args.speedup,
        missions_dir=args.missions,
    )
    app.run()
    return 0
