"""Step test from the tuning screen on hexa-sitl at speedup 1: key to drawn step.

The terminal UI (80×24, under Textual's pilot) starts its own hexa-sitl at ``--speedup``
(default 1), opens the tuning screen (F6) and flies ``--repeat`` roll rate steps with its
``t`` key, one after the other. Each is timed from the key to the step drawn on the
screen, and split into the flight (take-off, hover, step, landing: vehicle time, which
no ground station shortens), what follows the landing (finding the log, fetching its
stretch, cutting and measuring the dataset, drawing), and the fetch alone.

``--json`` prints ``{"speedup", "runs", "key_to_drawn_s", "flight_s",
"after_landing_s", "fetch_s", "fetched_bytes", "log_bytes", "each": [...]}`` with
medians of the runs; ``--show`` prints the last screen to stderr.
"""

from __future__ import annotations

import argparse
import asyncio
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


async def bench(speedup: float, repeat: int, show: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="hexagcs-bench-") as tmp:
        app = HexaApp(speedup=speedup, state_dir=Path(tmp) / "vehicle")
        each = []
        async with app.run_test(size=SIZE) as pilot:
            if not await _until(pilot, lambda: app.vehicle is not None, 60):
                raise SystemExit(f"no vehicle: {app.connection_state}")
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
                        "after_landing_s": round(wall - s.flight_wall_s, 3),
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
        "speedup": speedup,
        "runs": repeat,
        **{k: med(k) for k in ("key_to_drawn_s", "flight_s", "after_landing_s", "fetch_s")},
        "fetched_bytes": int(med("fetched_bytes")),
        "log_bytes": int(med("log_bytes")),
        "each": each,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    p.add_argument("--show", action="store_true", help="print the last screen to stderr")
    a = p.parse_args()
    out = asyncio.run(bench(a.speedup, a.repeat, a.show))
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            if k != "each":
                print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
