"""``hexagcs status|arm|disarm|mode|params|rc|logs|signing``: the ground station's commands.

Each command connects (``--connect ADDR``, or a local ``hexa-sitl`` without one), does
its work through :mod:`hexagcs.vehicle` and closes. Every session writes a ``.tlog`` in
``--tlog-dir`` (default ``./hexagcs-logs``), where downloaded logs go too. Errors are one
line with the exit code of :mod:`hexagcs.errors`; ``--json`` prints results as JSON.
"""

from __future__ import annotations

import argparse
import fnmatch
import math
import sys
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from hexagcs import jsontext
from hexagcs.errors import (
    EXIT_NO_VEHICLE,
    EXIT_OK,
    EXIT_REFUSED,
    FileFormatError,
    HexaError,
    NoVehicleError,
    UsageError,
)
from hexagcs.link import signing
from hexagcs.link.transfer import Progress
from hexagcs.tlog import DEFAULT_DIR, default_path
from hexagcs.vehicle import Vehicle, run_sync

# -- plumbing --------------------------------------------------------------------------


def _link_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("connection")
    g.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the vehicle's heartbeat (default %(default)s)",
    )
    g.add_argument(
        "--tlog-dir",
        type=Path,
        default=DEFAULT_DIR,
        metavar="DIR",
        help="where the session's .tlog (and downloaded logs) go (default %(default)s)",
    )
    g.add_argument("--no-tlog", action="store_true", help="do not write a .tlog")
    g.add_argument(
        "--speedup",
        default="1",
        metavar="N|max",
        help="speed of the local hexa-sitl started without --connect (default 1)",
    )
    g.add_argument(
        "--state-dir",
        type=Path,
        metavar="DIR",
        help="state directory of the local hexa-sitl (default: a temporary one)",
    )


def _speedup(text: str) -> float | str:
    if text.lower() == "max":
        return "max"
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v > 0:
        from hexagcs.errors import UsageError

        raise UsageError(f"--speedup must be > 0 or 'max', got {text!r}")
    return v


def _run(args: argparse.Namespace, func: Callable[[Vehicle], Awaitable[int]]) -> int:
    """Connect as the options say, run ``func``, turn stray OS errors into HexaErrors."""
    tlog = None if args.no_tlog else default_path(args.tlog_dir)
    try:
        return run_sync(
            func,
            getattr(args, "connect", None),
            timeout=args.timeout,
            tlog_path=tlog,
            speedup=_speedup(args.speedup),
            state_dir=args.state_dir,
        )
    except TimeoutError:
        raise NoVehicleError("timed out waiting for the vehicle") from None
    except OSError as exc:
        if exc.filename:
            raise FileFormatError(f"{exc.filename}: {exc.strerror or exc}") from exc
        raise NoVehicleError(f"link error: {exc.strerror or exc}") from exc


def _print_json(obj: Any) -> None:
    print(jsontext.dumps(obj, indent=1))


def _deg(x: float) -> float:
    return round(math.degrees(x), 3)


# -- status, arm, disarm, mode -----------------------------------------------------------


def _status(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        tm = v.telemetry
        wanted = {"ATTITUDE", "SYS_STATUS", "VFR_HUD"}
        try:
            await tm.wait_for(lambda t: wanted <= t.seen, 3.0)
        except TimeoutError:
            pass  # report what there is
        link = tm.link
        a, d = tm.attitude, tm.attitude_target
        out = {
            "system": v.target_system,
            "component": v.target_component,
            "autopilot": v.profile.key,
            "autopilot_label": v.profile.label,
            "mode": tm.mode_name,
            "armed": tm.armed,
            "time_boot_ms": tm.time_boot_ms,
            "attitude_deg": {"roll": _deg(a.roll), "pitch": _deg(a.pitch), "yaw": _deg(a.yaw)},
            "rates_dps": {"p": _deg(a.p), "q": _deg(a.q), "r": _deg(a.r)},
            "desired_rates_dps": {"p": _deg(d.p), "q": _deg(d.q), "r": _deg(d.r)},
            "altitude_m": round(tm.altitude, 3),
            "climb_mps": round(tm.climb, 3),
            "position_ned_m": [round(tm.position.x, 3), round(tm.position.y, 3), tm.position.z],
            "virtual_controls": tm.virtual.__dict__,
            "battery_v": tm.battery_voltage,
            "rc_channels": tm.rc_channels[:8],
            "servo_outputs": tm.servo_outputs[:8],
            "link": {
                "heartbeat_age_s": round(link.heartbeat_age, 3),
                "received": link.received,
                "lost": link.lost,
                "loss_percent": round(link.loss_percent, 2),
            },
            "messages": [f"[{t.severity_name}] {t.text}" for t in list(tm.messages)[-10:]],
        }
        if args.json:
            _print_json(out)
            return EXIT_OK
        print(
            f"vehicle {out['system']}/{out['component']} ({v.profile.label}): {out['mode']}, "
            f"{'ARMED' if out['armed'] else 'disarmed'}, vehicle time {tm.time_boot_ms / 1000:.1f} s"
        )
        att = out["attitude_deg"]
        print(
            f"attitude  roll {att['roll']:.1f}°  pitch {att['pitch']:.1f}°  yaw {att['yaw']:.1f}°"
        )
        print(f"altitude  {tm.altitude:.2f} m  climb {tm.climb:.2f} m/s")
        vc = tm.virtual
        print(f"virtual   Up {vc.up:.1f}  Uq {vc.uq:.1f}  Ur {vc.ur:.1f}  Uw {vc.uw:.1f} %")
        if tm.battery_voltage is not None:
            print(f"battery   {tm.battery_voltage:.2f} V")
        print(
            f"link      heartbeat {link.heartbeat_age:.2f} s ago, {link.received} received, "
            f"{link.lost} lost ({link.loss_percent:.1f} %)"
        )
        for m in out["messages"]:
            print(f"  {m}")
        return EXIT_OK

    return _run(args, go)


def _arm(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        if args.arm:

            def progress(state) -> None:
                if not state.ready:
                    print(f"waiting for pre-arm: {'; '.join(state.problems)}", file=sys.stderr)

            await v.arm(force=args.force, ready_timeout=args.ready_timeout, progress=progress)
        else:
            await v.action.disarm(force=args.force)
        state = "armed" if v.telemetry.armed else "disarmed"
        if args.json:
            _print_json({"armed": v.telemetry.armed, "mode": v.telemetry.mode_name})
        else:
            print(state)
        return EXIT_OK

    return _run(args, go)


def _mode(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        await v.action.set_mode(args.name)
        if args.json:
            _print_json({"mode": v.telemetry.mode_name, "custom_mode": v.telemetry.custom_mode})
        else:
            print(f"mode {v.telemetry.mode_name}")
        return EXIT_OK

    return _run(args, go)


# -- params ----------------------------------------------------------------------------


def _params(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        code = await _PARAM_ACTIONS[args.params_action](v, args)
        await _warn_partial_upload(v, args)
        return code

    return _run(args, go)


async def _warn_partial_upload(v: Vehicle, args: argparse.Namespace) -> None:
    """After the action (a ``params load`` of ``previous.param`` is the repair, and then
    says nothing): one line on stderr when the vehicle flies a half-done gain upload."""
    from hexagcs.uploads import partial_upload

    address = getattr(args, "connect", None)
    if address is None:
        return
    try:
        why = await partial_upload(v, address)
    except HexaError:
        return  # the action's own outcome stands; the next command asks again
    if why:
        print(f"hexagcs: warning: {why}", file=sys.stderr)


async def _params_list(v: Vehicle, args: argparse.Namespace) -> int:
    values = await v.param.fetch_all()
    pattern = (args.pattern or "*").upper()
    chosen = {n: values[n] for n in sorted(values) if fnmatch.fnmatchcase(n, pattern)}
    if args.json:
        _print_json(chosen)
    else:
        for n, val in chosen.items():
            print(f"{n:<16} {val:g}")
    return EXIT_OK


async def _params_get(v: Vehicle, args: argparse.Namespace) -> int:
    value = await v.param.get(args.name)
    if args.json:
        _print_json({"name": args.name, "value": value})
    else:
        print(f"{args.name:<16} {value:g}")
    return EXIT_OK


async def _params_set(v: Vehicle, args: argparse.Namespace) -> int:
    old = None
    try:
        old = (await v.param.get_info(args.name)).value
    except Exception:
        pass  # set() reports the problem
    value = await v.param.set(args.name, args.value)
    if args.json:
        _print_json({"name": args.name, "old": old, "value": value})
    else:
        print(f"{args.name} set to {value:g}" + (f" (was {old:g})" if old is not None else ""))
    return EXIT_OK


async def _params_upload(v: Vehicle, args: argparse.Namespace) -> int:
    report = await v.param.load(args.file)
    if args.json:
        _print_json(report.as_dict())
    else:
        detail = args.params_action == "upload"
        for e in report.entries:
            if e.status == "refused":
                print(f"{e.name:<16} refused: {e.reason}")
            elif e.status == "unanswered":
                print(f"{e.name:<16} no answer: {e.reason}")
            elif detail:
                was = f" (was {e.old:g})" if e.status == "set" and e.old is not None else ""
                print(f"{e.name:<16} {e.status} {e.new:g}{was}")
        print(
            f"{report.count('set')} set, {report.count('unchanged')} unchanged, "
            f"{report.count('refused')} refused, {report.count('unanswered')} unanswered"
        )
    # The codes of ``params set``: a refusal by the vehicle wins over a lost answer.
    if report.refused:
        return EXIT_REFUSED
    return EXIT_NO_VEHICLE if report.unanswered else EXIT_OK


async def _params_save(v: Vehicle, args: argparse.Namespace) -> int:
    n = await v.param.save(
        args.file, comments=(f"saved by hexagcs {time.strftime('%Y-%m-%d %H:%M:%S')}",)
    )
    if args.json:
        _print_json({"file": str(args.file), "count": n})
    else:
        print(f"saved {n} parameters to {args.file}")
    return EXIT_OK


async def _params_diff(v: Vehicle, args: argparse.Namespace) -> int:
    diffs = await v.param.diff(args.file)
    if args.json:
        _print_json([{"name": d.name, "file": d.a, "vehicle": d.b} for d in diffs])
    else:
        for d in diffs:
            veh = "missing" if d.b is None else f"{d.b:g}"
            print(f"{d.name:<16} file {d.a:g}  vehicle {veh}")
        print(f"{len(diffs)} differences")
    return EXIT_OK


_PARAM_ACTIONS = {
    "list": _params_list,
    "get": _params_get,
    "set": _params_set,
    "load": _params_upload,
    "upload": _params_upload,
    "save": _params_save,
    "diff": _params_diff,
}


# -- rc --------------------------------------------------------------------------------


def _rc(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        tm = v.telemetry
        await tm.wait_for(lambda t: "ATTITUDE" in t.seen, 3.0)

        def snapshot() -> dict[str, Any]:
            a = tm.attitude
            return {
                "time_boot_ms": tm.time_boot_ms,
                "roll_deg": _deg(a.roll),
                "pitch_deg": _deg(a.pitch),
                "yaw_deg": _deg(a.yaw),
                "altitude_m": round(tm.altitude, 3),
                "mode": tm.mode_name,
                "armed": tm.armed,
            }

        start = snapshot()
        v.manual.sticks.set(args.roll, args.pitch, args.yaw, args.throttle)
        v.manual.start(rate_hz=args.rate, vehicle_time=True)
        try:
            await tm.sleep(args.duration)
        finally:
            await v.manual.stop()
        end = snapshot()
        if args.json:
            _print_json({"sent": v.manual.sent, "start": start, "end": end})
        else:
            print(f"sent {v.manual.sent} overrides over {args.duration:g} s of vehicle time")
            for label, s in (("start", start), ("end", end)):
                print(
                    f"{label:<5} roll {s['roll_deg']:.1f}°  pitch {s['pitch_deg']:.1f}°  "
                    f"yaw {s['yaw_deg']:.1f}°  altitude {s['altitude_m']:.2f} m  {s['mode']}"
                )
        return EXIT_OK

    return _run(args, go)


# -- logs ------------------------------------------------------------------------------


class _ProgressBar:
    """One self-rewriting line on stderr."""

    def __init__(self) -> None:
        self.last = 0.0

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        if now - self.last < 0.2 and p.done < p.total:
            return
        self.last = now
        width = 30
        filled = int(width * p.fraction)
        eta = "" if p.eta is None else f" {p.eta:4.0f} s left"
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {p.done / 1e6:7.2f}/{p.total / 1e6:.2f} MB"
            f" {p.rate / 1e6:5.2f} MB/s{eta}   "
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.last:
            sys.stderr.write("\n")


def _logs(args: argparse.Namespace) -> int:
    async def go(v: Vehicle) -> int:
        action = args.logs_action
        if action == "list":
            entries = await v.logs.list()
            if args.json:
                _print_json([e.__dict__ for e in entries])
            else:
                for e in entries:
                    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(e.time_utc))
                    print(f"{e.id:5d} {e.size:12d} bytes  {when}")
                print(f"{len(entries)} logs")
            return EXIT_OK
        if action == "erase":
            await v.logs.erase()
            if args.json:
                _print_json({"erased": True})
            else:
                print("logs erased")
            return EXIT_OK
        out = (
            args.out
            if args.out is not None
            else args.tlog_dir / f"log{args.id}{v.profile.log_suffix}"
        )
        bar = _ProgressBar() if sys.stderr.isatty() and not args.json else None
        try:
            result = await v.logs.download(
                args.id, out, progress=bar, method=args.method, resume=not args.no_resume
            )
        finally:
            if bar is not None:
                bar.close()
        if args.json:
            _print_json(result.as_dict())
        else:
            print(
                f"log {result.log_id}: {result.size} bytes to {result.path} in "
                f"{result.seconds:.1f} s ({result.rate / 1e6:.2f} MB/s, {result.method})"
            )
        return EXIT_OK

    return _run(args, go)


# -- signing ---------------------------------------------------------------------------


def _signing_lines(state: dict[str, Any], accepted: bool) -> list[str]:
    if state["signing"]:
        ours = f"signing with key {state['key_fingerprint']} (link id {state['link_id']})"
    else:
        ours = "not signing (no --signing-key-file)"
    if state["vehicle_signs"] is None:
        theirs = "no heartbeat seen"
    elif not state["vehicle_signs"]:
        theirs = "does not sign"
    elif state["vehicle_key_matches"] is None:
        theirs = "signs (key unknown: we have none)"
    else:
        theirs = "signs with our key" if state["vehicle_key_matches"] else "signs with another key"
    return [
        f"hexagcs   {ours}",
        f"vehicle   {theirs}",
        f"commands  {'answered' if accepted else 'not answered'}",
    ]


def _signing(args: argparse.Namespace) -> int:
    action = args.signing_action or "status"
    if action == "keygen":
        key = signing.write_new_key_file(args.file)
        if args.json:
            _print_json({"file": str(args.file), "key_fingerprint": signing.fingerprint(key)})
        else:
            print(f"new key {signing.fingerprint(key)} written to {args.file} (owner only)")
        return EXIT_OK
    new_key: bytes | None = None
    if action == "setup":
        if (args.key_file is None) == (args.passphrase is None):
            raise UsageError("signing setup takes --key-file FILE or a PASSPHRASE")
        if args.key_file is not None:
            new_key = signing.load_key_file(args.key_file)
        else:
            new_key = signing.passphrase_key(args.passphrase)

    async def go(v: Vehicle) -> int:
        if action == "status":
            accepted = await v.commands_accepted()
        else:
            await v.setup_signing(new_key)
            accepted = True
        state = v.conn.signing.as_dict()
        if args.json:
            _print_json({**state, "commands_answered": accepted})
        else:
            if action == "setup":
                print(f"signing set up on vehicle {v.target_system}/{v.target_component}")
            elif action == "remove":
                print(f"signing removed from vehicle {v.target_system}/{v.target_component}")
            for line in _signing_lines(state, accepted):
                print(line)
            if action == "setup":
                where = args.key_file if args.key_file is not None else "KEY (the passphrase)"
                print(f"give --signing-key-file {where} to hexagcs from now on")
        if not accepted:
            raise v.conn.no_answer("the vehicle did not answer a command")
        return EXIT_OK

    return _run(args, go)


# -- registration ----------------------------------------------------------------------


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ground-station commands to the ``hexagcs`` parser."""
    p = sub.add_parser("status", help="connect and print the vehicle's state")
    _link_options(p)
    p.set_defaults(func=_status)

    for name, arm in (("arm", True), ("disarm", False)):
        p = sub.add_parser(name, help=f"{name} the motors (refusals exit 4 with the reason)")
        p.add_argument("--force", action="store_true", help="skip the checks (magic 21196)")
        if arm:
            p.add_argument(
                "--ready-timeout",
                type=float,
                default=60.0,
                metavar="S",
                help="seconds to wait for the pre-arm checks to pass (default %(default)s)",
            )
        _link_options(p)
        p.set_defaults(func=_arm, arm=arm)

    p = sub.add_parser("mode", help="change flight mode (STABILIZE, ALT_HOLD, LAND, SYSTEMID, …)")
    p.add_argument("name", help="mode name or number")
    _link_options(p)
    p.set_defaults(func=_mode)

    p = sub.add_parser("params", help="list, get, set, load, save, diff or upload parameters")
    ps = p.add_subparsers(dest="params_action", metavar="ACTION", required=True)
    q = ps.add_parser("list", help="every parameter (optionally matching a pattern)")
    q.add_argument("pattern", nargs="?", help="shell pattern, e.g. 'ATC_RAT_*'")
    q = ps.add_parser("get", help="one parameter")
    q.add_argument("name")
    q = ps.add_parser("set", help="set one parameter and verify the echo")
    q.add_argument("name")
    q.add_argument("value", type=float)
    for action, text in (
        ("load", "set every parameter of a .param file (summary)"),
        ("upload", "upload a gains file, reporting each parameter"),
        ("save", "write every parameter to a .param file"),
        ("diff", "compare a .param file with the vehicle"),
    ):
        q = ps.add_parser(action, help=text)
        q.add_argument("file", type=Path)
    for q in ps.choices.values():
        _link_options(q)
        q.add_argument("--json", action="store_true", default=argparse.SUPPRESS)
    p.set_defaults(func=_params)

    p = sub.add_parser("rc", help="RC override: hold the sticks for a while, then release")
    p.add_argument("--roll", type=float, default=0.0, help="−1…1 (default 0)")
    p.add_argument("--pitch", type=float, default=0.0, help="−1…1 (default 0)")
    p.add_argument("--yaw", type=float, default=0.0, help="−1…1 (default 0)")
    p.add_argument("--throttle", type=float, default=0.0, help="0…1 (default 0)")
    p.add_argument("--duration", type=float, default=2.0, metavar="S", help="vehicle seconds")
    p.add_argument("--rate", type=float, default=50.0, metavar="HZ", help="overrides per second")
    _link_options(p)
    p.set_defaults(func=_rc)

    p = sub.add_parser("logs", help="list, download or erase onboard logs")
    ls = p.add_subparsers(dest="logs_action", metavar="ACTION", required=True)
    ls.add_parser("list", help="the onboard logs")
    q = ls.add_parser("download", help="download one log (resumable)")
    q.add_argument("id", type=int)
    q.add_argument(
        "--out", type=Path, metavar="PATH", help="default: TLOG_DIR/logID.bin (.ulg for PX4)"
    )
    q.add_argument("--method", choices=("auto", "ftp", "log"), default="auto")
    q.add_argument("--no-resume", action="store_true", help="start over, ignoring a .part")
    ls.add_parser("erase", help="erase every onboard log")
    for q in ls.choices.values():
        _link_options(q)
        q.add_argument("--json", action="store_true", default=argparse.SUPPRESS)
    p.set_defaults(func=_logs)

    p = sub.add_parser(
        "signing",
        help="MAVLink 2 signing: show its state, set up or remove a key, make a key file",
        description="Without an action: what hexagcs signs with, what the vehicle signs "
        "with and whether it answers our commands (exit 6 when it ignores them for "
        "signing).",
    )
    # Without an action: status with the default connection options (given after an
    # action they apply to it; on both levels argparse would let the action's defaults win).
    p.set_defaults(
        func=_signing,
        signing_action=None,
        timeout=10.0,
        tlog_dir=DEFAULT_DIR,
        no_tlog=False,
        speedup="1",
        state_dir=None,
    )
    ss = p.add_subparsers(dest="signing_action", metavar="ACTION")
    ss.add_parser("status", help="the state (the default)")
    q = ss.add_parser(
        "setup",
        help="send SETUP_SIGNING with a key, then sign with it (signed with the current "
        "--signing-key-file when the vehicle has a key)",
    )
    q.add_argument("--key-file", type=Path, metavar="FILE", help="the new key's file")
    q.add_argument("passphrase", nargs="?", help="or a passphrase (SHA-256, like MAVProxy)")
    ss.add_parser("remove", help="remove signing from the vehicle (needs its key)")
    q = ss.add_parser("keygen", help="write a new random key file (64 hex digits)")
    q.add_argument("file", type=Path)
    for q in ss.choices.values():
        if q.prog.split()[-1] != "keygen":
            _link_options(q)
        q.add_argument("--json", action="store_true", default=argparse.SUPPRESS)
