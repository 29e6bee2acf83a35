"""Helpers for the terminal UI tests (no tests here).

The UI runs under Textual's pilot at 80×24 against a real ``hexa-sitl``. Waiting is on
conditions with time-outs; keys are posted straight to the app because ``Pilot.press``
waits for the process to go idle after every key, which a UI streaming RC overrides and
drawing 50 Hz telemetry never quite does (each press would cost up to two seconds).
"""

from __future__ import annotations

import asyncio
import io
import time
import unicodedata
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from textual import events
from textual.app import App
from textual.pilot import Pilot

from hexagcs.link.telemetry import Telemetry

SIZE = (80, 24)


#: With ``cpu=True``, wall seconds allowed per second of CPU time, plus a constant.
CPU_CEILING_FACTOR, CPU_CEILING_S = 10.0, 30.0


async def until(
    pilot: Pilot,
    cond: Callable[[], object],
    timeout: float = 20.0,
    tm: Telemetry | None = None,
    cpu: bool = False,
) -> bool:
    """Wait until ``cond()`` is true or ``timeout`` seconds pass; returns the last value.

    With the vehicle's telemetry ``tm``, ``timeout`` is of the vehicle's own time as well
    as of wall time (:meth:`Telemetry.patience`): what the vehicle does takes its time.
    With ``cpu``, it is of this process's CPU time (every thread), within a wall ceiling:
    what the ground station computes (identification, tuning) takes the CPU it needs,
    however many other processes share the machine.
    """
    if cpu:
        c0, ceiling = time.process_time(), time.monotonic()
        ceiling += CPU_CEILING_FACTOR * timeout + CPU_CEILING_S

        def waited() -> bool:
            return time.process_time() - c0 > timeout or time.monotonic() > ceiling

    elif tm is not None:
        waited = tm.patience(timeout)
    else:
        end = time.monotonic() + timeout

        def waited() -> bool:
            return time.monotonic() > end

    while not cond():
        if waited():
            return bool(cond())
        await pilot.pause(0.05)
    return True


async def keys(pilot: Pilot, *names: str, gap: float = 0.02) -> None:
    """Post key presses (Textual key names, or single characters) to the app."""
    for name in names:
        char: str | None
        if len(name) == 1:
            char = name
            key = {" ": "space", "/": "slash", ".": "full_stop", "-": "minus", "_": "underscore",
                   "+": "plus"}.get(name, name)  # fmt: skip
        else:
            key = name
            try:
                char = unicodedata.lookup(name.upper().replace("_", " "))
            except KeyError:
                char = None
        pilot.app.post_message(events.Key(key, char))
        await pilot.pause(gap)


async def type_text(pilot: Pilot, text: str) -> None:
    """Type ``text`` into the focused input."""
    await keys(pilot, *text, gap=0.01)


def screen_text(app: App) -> str:
    """The current screen as plain text, as a terminal would show it."""
    width, height = app.size
    console = Console(
        width=width,
        height=height,
        file=io.StringIO(),
        force_terminal=True,
        color_system="truecolor",
        record=True,
        legacy_windows=False,
    )
    console.print(
        app.screen._compositor.render_update(full=True, screen_stack=app._background_screens)
    )
    return console.export_text()


def screenshot(app: App, path: Path) -> str:
    """Save an SVG screenshot to ``path``; returns its text."""
    app.save_screenshot(path.name, str(path.parent))
    return path.read_text()


async def connected(pilot: Pilot, timeout: float = 30.0) -> None:
    """Wait for the app's vehicle connection and first telemetry."""
    app = pilot.app
    ok = await until(pilot, lambda: app.vehicle is not None, timeout)
    assert ok, f"no vehicle: {app.connection_state}"
    tm = app.vehicle.telemetry
    assert await until(pilot, lambda: "ATTITUDE" in tm.seen, 10.0)


async def hover_with_keys(pilot: Pilot, app: App, above_m: float) -> None:
    """Fly the connected vehicle up with the flight screen's keys: ALT_HOLD, arm at mid
    stick, climb at 0.8 until above ``above_m``, then mid stick (which holds the height)."""
    v = app.vehicle
    tm = v.telemetry
    assert await until(pilot, lambda: v.manual.running and v.manual.sent > 5)
    await keys(pilot, "2")
    assert await until(pilot, lambda: tm.mode_name == "ALT_HOLD", 10, tm)
    await keys(pilot, "h", "r")
    assert await until(pilot, lambda: tm.armed, 10, tm), list(tm.messages)[-3:]
    await keys(pilot, *"wwwwww")
    assert v.manual.sticks.throttle == 0.8
    assert await until(pilot, lambda: tm.altitude > above_m, 30, tm), (
        tm.armed,
        tm.mode_name,
        tm.altitude,
        tm.rc_channels[:4],
        list(tm.messages)[-3:],
    )
    await keys(pilot, "h")


def address_of(sitl) -> str:
    """The address of a started ``hexa-sitl`` fixture, once it answers a heartbeat."""
    sitl.client().close()  # waits (with a time-out) for the first heartbeat
    return f"udpout:127.0.0.1:{sitl.port}"


def run(coro) -> None:
    """Run an async test body."""
    asyncio.run(coro)
