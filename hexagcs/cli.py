"""The ``hexagcs`` command line.

Each concern registers its own sub-commands (``register(subparsers)`` in its ``cli``
module) so this file only wires them together and turns errors into one line and an exit
code: 0 ok, 2 usage, 3 no vehicle, 4 refused by the vehicle, 5 file or format error, 6 the
vehicle requires MAVLink signing and ignores us (no key, or another key).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from hexagcs import __version__
from hexagcs.errors import EXIT_USAGE, HexaError
from hexagcs.link import signing
from hexagcs.workers import single_threaded_blas

# Modules with a ``register(subparsers)`` function, in the order --help lists them, and
# the commands each registers. The command modules import numpy, scipy, python-control and
# matplotlib for their work; importing all eight took longer than some commands run, so a
# command line that names its command imports only the module that owns it (a test holds
# this table to what the modules register).
_COMMAND_MODULES = {
    "hexagcs.simcmd": ("sim",),
    "hexagcs.corecli": ("status", "arm", "disarm", "mode", "params", "rc", "logs", "signing"),
    "hexagcs.campaigns.cli": ("campaign",),
    "hexagcs.ident.cli": ("ident",),
    "hexagcs.ident.envelope_cli": ("envelope",),
    "hexagcs.tune.cli": ("tune",),
    "hexagcs.tune.autotune_cli": ("autotune", "verify"),
    "hexagcs.robust.cli": ("robust",),
    "hexagcs.filters.cli": ("filters",),
    "hexagcs.tui.cli": ("fly",),
}
# Options of the top level that take a value (so that the value is not taken for the command).
_VALUE_OPTIONS = ("--connect", "--signing-key-file")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like argparse but shorter
        self.exit(EXIT_USAGE, f"hexagcs: error: {message}\n")


def command_in(argv: Sequence[str]) -> str | None:
    """The sub-command an argument list names, or None (none given, or only options)."""
    args = iter(argv)
    for token in args:
        if token == "--":
            return next(args, None)
        if token in _VALUE_OPTIONS:
            next(args, None)
        elif not token.startswith("-"):
            return token
    return None


def _modules_for(argv: Sequence[str] | None) -> list[str]:
    """The command modules to import: the one owning the command named, else all (for
    --help, and for argparse to list the choices of a command it does not know)."""
    if argv is not None:
        command = command_in(argv)
        for modname, commands in _COMMAND_MODULES.items():
            if command in commands:
                return [modname]
    return list(_COMMAND_MODULES)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``hexagcs`` parser; given ``argv``, with only the sub-command it names (all of
    them when it names none)."""
    parser = _Parser(prog="hexagcs", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"hexagcs {__version__}")
    parser.add_argument(
        "--connect",
        metavar="ADDR",
        help="vehicle address (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT); "
        "default: start a local hexa-sitl",
    )
    parser.add_argument(
        "--signing-key-file",
        metavar="KEY",
        type=Path,
        help="sign everything sent with this MAVLink 2 key (the format hexa-sitl "
        "--signing-key-file reads: 64 hex digits, 32 raw bytes or a passphrase)",
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for modname in _modules_for(argv):
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("hexagcs"):
                continue  # a concern not installed in this build
            raise
        module.register(sub)
    # --json is accepted after the command too (``hexagcs status --json``).
    for command in sub.choices.values():
        try:
            command.add_argument(
                "--json",
                action="store_true",
                default=argparse.SUPPRESS,
                help="machine-readable output",
            )
        except argparse.ArgumentError:
            pass  # the command declares its own
        # ... and --signing-key-file, so that ``hexagcs fly --signing-key-file KEY`` works.
        command.add_argument(
            "--signing-key-file",
            metavar="KEY",
            type=Path,
            default=argparse.SUPPRESS,
            help="sign everything sent with this MAVLink 2 key",
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    single_threaded_blas()  # before the commands import numpy
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        key_file = getattr(args, "signing_key_file", None)
        signing.use_by_default(None if key_file is None else signing.load_key_file(key_file))
        return int(args.func(args) or 0)
    except HexaError as exc:
        print(f"hexagcs: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("hexagcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
