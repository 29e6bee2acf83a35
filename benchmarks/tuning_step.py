"""Step test from the tuning screen on hexa-sitl at speedup 1: key to drawn step.

The terminal UI (80×24, under Textual's pilot) starts its own hexa-sitl at ``--speedup``
(default 1), opens the tuning screen (F6) and flies ``--repeat`` roll rate steps with its
``t`` key, one after the other. With ``--hover`` (the default) the keys first take the
vehicle up to a hover in ALT_HOLD, and each step is flown from there, the log's stretch
fetched while armed; with ``--ground`` each step takes off and lands. Each is timed from
the key to the step drawn on the screen, and split into the flight (vehicle time, which
no ground station shortens: the step and the half second after it from a hover; take-off,
hover, step and landing from the ground), what follows it (finding the log, fetching its
stretch, cutting and measuring the dataset, drawing), the wait for the log to stop
growing (``log_wait_s``, where the profile asks for it: ArduCopter) and the fetch alone.

With ``--arducopter`` the vehicle is ArduPilot's ArduCopter SITL (``$HEXAGCS_ARDUCOPTER``,
the hexarotor, speaking first to the UI's ``udpin`` port) at ``--speedup`` (10 by default
there, as its steps in ACRO want): each step takes off and lands (ArduCopter serves no
log while armed), and the stretch is fetched from a log of the whole flight.

``--json`` prints ``{"vehicle", "speedup", "start", "runs", "key_to_drawn_s", "flight_s",
"after_flight_s", "log_wait_s", "fetch_s", "fetched_bytes", "log_bytes", "fetched_share",
"each": [...]}`` with medians of the runs; ``--show`` prints the last screen to stderr.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from textual import events

from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.tuning import TuningScreen

SIZE = (80, 24)


async def _until(pilot, cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        await pilot.pause(0.02)
    return True


def _key(app, key: str) -> None:
    app.post_message(events.Key(key, key if len(key) == 1 else None))


async def _take_off(app, pilot) -> None:
    """ALT_HOLD, arm at mid stick, climb to 4 m and hold there, with the flight keys."""
    tm = app.vehicle.telemetry
    for key, cond in (
        ("2", lambda: tm.mode_name == "ALT_HOLD"),
        ("h", lambda: True),
        ("r", lambda: tm.armed),
    ):
        _key(app, key)
        if not await _until(pilot, cond, 30):
            raise SystemExit(f"take-off: {key} did nothing ({tm.mode_name})")
    for _ in range(6):
        _key(app, "w")
    if not await _until(pilot, lambda: tm.altitude > 4.0, 60):
        raise SystemExit(f"take-off: at {tm.altitude:.1f} m")
    _key(app, "h")
    await _until(pilot, lambda: abs(tm.climb) < 0.2, 20)


def _arducopter(workdir: Path, speedup: float):
    """ArduCopter's SITL as the tests start it (``tests/arducopter.py``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from arducopter import ENV_VAR, ArduCopterSitl, binary

    if binary() is None:
        raise SystemExit(f"--arducopter needs {ENV_VAR}: the path of an arducopter SITL build")
    return ArduCopterSitl(workdir, speedup)


async def bench(
    speedup: float, repeat: int, show: bool, hover: bool = True, arducopter: bool = False
) -> dict:
    with tempfile.TemporaryDirectory(prefix="hexagcs-bench-") as tmp, contextlib.ExitStack() as st:
        if arducopter:
            sitl = st.enter_context(_arducopter(Path(tmp) / "arducopter", speedup))
            app = HexaApp(sitl.address)
        else:
            app = HexaApp(speedup=speedup, state_dir=Path(tmp) / "vehicle")
        each = []
        async with app.run_test(size=SIZE) as pilot:
            if not await _until(pilot, lambda: app.vehicle is not None, 60):
                raise SystemExit(f"no vehicle: {app.connection_state}")
            if hover:
                await _take_off(app, pilot)
            _key(app, "f6")
            await _until(pilot, lambda: isinstance(app.screen, TuningScreen), 10)
            screen = app.screen
            if not await _until(pilot, lambda: screen.table is not None, 60):
                raise SystemExit("the tuning screen read no gains")
            screen.tests_dir = Path(tmp) / "steps"
            for k in range(repeat):
                t0 = time.monotonic()
                _key(app, "t")
                done = await _until(pilot, lambda k=k: len(screen.tests["roll"]) > k, 600)
                if not done:
                    raise SystemExit(f"step {k + 1}: {screen.result_text()}")
                await pilot.pause(0)  # the redraw it queued
                wall = time.monotonic() - t0
                s = screen.tests["roll"][-1]
                each.append(
                    {
                        "key_to_drawn_s": round(wall, 3),
                        "flight_s": round(s.flight_wall_s, 3),
                        "after_flight_s": round(wall - s.flight_wall_s, 3),
                        "from_hover": s.from_hover,
                        "log_wait_s": round(s.log_wait_s, 3),
                        "fetch_s": round(s.fetch_s, 3),
                        "fetched_bytes": s.fetched_bytes,
                        "log_bytes": s.log_bytes,
                        "rise_s": s.metrics.get("rise_s"),
                        "overshoot_pct": s.metrics.get("overshoot_pct"),
                    }
                )
                await _until(pilot, lambda: not screen.busy, 30)
            if show:
                from io import StringIO

                from rich.console import Console

                console = Console(width=SIZE[0], file=StringIO(), record=True)
                console.print(screen._compositor.render_update(full=True))
                print(console.export_text(), file=sys.stderr)

    def med(key: str) -> float:
        return round(statistics.median(e[key] for e in each), 3)

    return {
        "vehicle": "arducopter" if arducopter else "hexa-sitl",
        "speedup": speedup,
        "start": "hover" if hover else "ground",
        "runs": repeat,
        **{
            k: med(k)
            for k in ("key_to_drawn_s", "flight_s", "after_flight_s", "log_wait_s", "fetch_s")
        },
        "fetched_bytes": int(med("fetched_bytes")),
        "log_bytes": int(med("log_bytes")),
        "fetched_share": round(
            statistics.median(e["fetched_bytes"] / e["log_bytes"] for e in each), 4
        ),
        "each": each,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speedup", type=float, default=None, help="1, or 10 with --arducopter")
    p.add_argument("--repeat", type=int, default=3)
    start = p.add_mutually_exclusive_group()
    start.add_argument("--hover", dest="hover", action="store_true", default=True)
    start.add_argument("--ground", dest="hover", action="store_false")
    p.add_argument("--arducopter", action="store_true", help="ArduCopter's SITL (from the ground)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--show", action="store_true", help="print the last screen to stderr")
    a = p.parse_args()
    speedup = a.speedup if a.speedup is not None else (10.0 if a.arducopter else 1.0)
    hover = a.hover and not a.arducopter  # ArduCopter lands for its log anyway
    out = asyncio.run(bench(speedup, a.repeat, a.show, hover, a.arducopter))
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            if k != "each":
                print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
