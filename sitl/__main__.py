"""``hexa-sitl``: the simulated multirotor as a MAVLink 2 vehicle on UDP.

Run ``hexa-sitl --help`` for the options; ``docs/sitl.md`` describes ports, messages,
rates and protocols.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

FRAMES = {"quad": 1, "hexa": 2, "octa": 3}  # FRAME_CLASS values

EPILOG = """\
ports:
  The vehicle listens on --listen (UDP, default 127.0.0.1:14560) and answers every
  address that sends to it, several at once; --out pushes to ground stations that listen
  (ArduPilot's convention is udp 14550). --instance N adds 10*N to every port, so
  several vehicles can run side by side with the same command line.

examples:
  hexa-sitl --state-dir vehicle1 --speedup 20
  mavproxy.py --master=udpout:127.0.0.1:14560
  hexa-sitl --out 127.0.0.1:14550          # then: mavproxy.py --master=udpin:0.0.0.0:14550

modes: STABILIZE 0, ALT_HOLD 2, LAND 9, SYSTEMID 25 (entering it starts the onboard
  excitation configured by the SID_* parameters). State (params.json, signing.json,
  logs/) lives in --state-dir. SIGINT/SIGTERM stop cleanly with the log closed.
"""


def _speedup(text: str) -> float | None:
    if text.lower() == "max":
        return None
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError("speedup must be > 0 or 'max'")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``hexa-sitl``."""
    p = argparse.ArgumentParser(
        prog="hexa-sitl",
        description="Simulated multirotor (hexa by default) speaking MAVLink 2 over UDP "
        "like an ArduCopter SITL.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--listen",
        default="127.0.0.1:14560",
        metavar="HOST:PORT",
        help="UDP address to listen on; every peer that sends to it is answered "
        "(default %(default)s)",
    )
    p.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="HOST:PORT",
        help="also send to a ground station listening there (repeatable; e.g. 127.0.0.1:14550)",
    )
    p.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        metavar="N|max",
        help="simulation speed: 1 real time (default), N times faster in lockstep with the "
        "wall clock, or 'max' as fast as the CPU allows",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of all randomness (default 0)")
    p.add_argument(
        "--frame",
        choices=sorted(FRAMES),
        help="airframe; sets FRAME_CLASS (stored) before start. Default: the stored value "
        "(hexa on a fresh state directory)",
    )
    p.add_argument(
        "--state-dir",
        type=Path,
        default=Path("."),
        metavar="DIR",
        help="where parameters (params.json), the signing key (signing.json) and logs "
        "(logs/) persist (default: the current directory, like ArduPilot's SITL)",
    )
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="instance number: adds 10*N to the --listen and --out ports (default 0)",
    )
    p.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help="set this MAVLink 2 signing key at start (64 hex digits, 32 raw bytes, or a "
        "passphrase hashed with SHA-256 like MAVProxy's 'signing setup'); stored in the "
        "state directory",
    )
    p.add_argument(
        "--bulk-rate",
        type=float,
        default=None,
        metavar="PKT/S",
        help="packets per second and peer for parameter lists, log and FTP downloads "
        "(default 25000, about 2.7 MB/s of log data)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="print every STATUSTEXT on stderr")
    return p


def _shift(addr: tuple[str, int], instance: int) -> tuple[str, int]:
    return (addr[0], addr[1] + 10 * instance if addr[1] else 0)


def _hover_reset(params) -> str | None:
    """Put back the physical parameters of a stored state that cannot hover.

    Returns the one-line notice, or None when the stored state hovers.
    """
    from sitl.model.plant import hover_failure, hover_reset
    from sitl.params import defaults

    why = hover_failure(params)
    if why is None:
        return None
    fixed = hover_reset(params, defaults())
    change = ", ".join(f"{k} {params[k]:g} -> {v:g}" for k, v in fixed.items())
    refused = params.update(fixed)
    if refused or hover_failure(params) is not None:
        return None  # left to the vehicle's own error below
    return f"stored parameters {why}; reset to defaults: {change}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hexa-sitl``."""
    args = build_parser().parse_args(argv)

    # Imported after argument parsing so that --help answers without loading numba.
    from sitl.fileio import remove_stale_temporaries
    from sitl.link import mav, signing
    from sitl.link.server import Server, echo_stderr, parse_hostport
    from sitl.params import ParamStore
    from sitl.vehicle import Vehicle

    try:
        listen = _shift(parse_hostport(args.listen), args.instance)
        outs = [_shift(parse_hostport(o), args.instance) for o in args.out]
    except ValueError as exc:
        print(f"hexa-sitl: {exc}", file=sys.stderr)
        return 2

    state = args.state_dir
    state.mkdir(parents=True, exist_ok=True)
    notices: list[tuple[int, str]] = []
    for name in ("params.json", "signing.json", "logs/LASTLOG.TXT"):
        # Left by a process killed mid-write; the file itself is whole (atomic rename).
        remove_stale_temporaries(state / name)
    params = ParamStore(state / "params.json")
    if params.load_error:
        print(f"hexa-sitl: {params.load_error}", file=sys.stderr)
        notices.append((mav.SEV_CRITICAL, params.load_error))
    if args.frame is not None and params["FRAME_CLASS"] != FRAMES[args.frame]:
        # A frame comes with the settings it needs to fly (e.g. the quad's 4S battery).
        from sitl.model.airframe import FRAME_PRESETS

        params.update({"FRAME_CLASS": FRAMES[args.frame], **FRAME_PRESETS[FRAMES[args.frame]]})

    reset = _hover_reset(params)
    if reset:
        print(f"hexa-sitl: {reset}", file=sys.stderr)
        notices.append((mav.SEV_CRITICAL, reset))

    sig = signing.Signing(state / "signing.json")
    if sig.load_error:
        print(f"hexa-sitl: {sig.load_error}", file=sys.stderr)
        notices.append((mav.SEV_WARNING, sig.load_error))
    if args.signing_key_file is not None:
        try:
            sig.set_key(signing.key_from_text(args.signing_key_file.read_bytes()))
        except (OSError, ValueError) as exc:
            print(f"hexa-sitl: signing key file: {exc}", file=sys.stderr)
            return 2

    try:
        vehicle = Vehicle(params, seed=args.seed, state_dir=state)
    except (ValueError, KeyError) as exc:
        # Parameters the physics cannot fly with (e.g. a frame that cannot hover).
        print(f"hexa-sitl: cannot build the vehicle: {exc}", file=sys.stderr)
        return 1
    # Before listening: a ground station that connects gets its heartbeat at once.
    vehicle.core.warm_up()

    kwargs = {} if args.bulk_rate is None else {"bulk_rate": args.bulk_rate}
    try:
        server = Server(
            vehicle,
            listen=listen,
            outs=outs,
            speedup=args.speedup,
            signing=sig,
            notices=notices,
            echo=echo_stderr if args.verbose else None,
            **kwargs,
        )
    except OSError as exc:
        print(f"hexa-sitl: cannot listen on {listen[0]}:{listen[1]}: {exc}", file=sys.stderr)
        vehicle.close()
        return 1

    def _stop(signum: int, frame: object) -> None:
        server.stop()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)

    host, port = server.address[:2]
    speed = "max" if args.speedup is None else f"{args.speedup:g}"
    print(
        f"hexa-sitl: {vehicle.frame_name} listening on udp {host}:{port}, speedup {speed}, "
        f"state in {state}",
        file=sys.stderr,
        flush=True,
    )
    try:
        server.run()
    finally:
        server.close()
        vehicle.close()
        print("hexa-sitl: stopped, log closed", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
