"""Logs screen against a real hexa-sitl: a flight's log is listed, downloaded, erased."""

from __future__ import annotations

from test_tui_support import (
    SIZE,
    address_of,
    connected,
    keys,
    run,
    screen_text,
    screenshot,
    type_text,
    until,
)

from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.dialogs import ConfirmScreen, PromptScreen
from hexagcs.tui.screens.logs import LogsScreen, default_path, human_size


def test_helpers():
    assert human_size(999) == "999 B"
    assert human_size(210_081) == "210.1 kB"
    assert human_size(3_400_000) == "3.40 MB"
    assert default_path(7).endswith("log_007.bin")


def test_download_and_erase(start_sitl, tmp_path):
    # The UI holds the sticks from the moment it connects; the vehicle's radio failsafe
    # fires after RC_OVERRIDE_TIME (3 s) of vehicle time without them. At speedup 2 a
    # stall of the UI's event loop on a loaded machine must last 1.5 s of wall time to
    # land the vehicle before the test has seen it armed (at 10 it took 0.3 s).
    sitl = start_sitl(speedup=2)
    app = HexaApp(address_of(sitl))
    target = tmp_path / "down" / "flight.bin"

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            tm = app.vehicle.telemetry
            # A short arming on the ground writes a log (STABILIZE, throttle at zero).
            await keys(pilot, "r")
            assert await until(pilot, lambda: tm.armed, 10, tm), list(tm.messages)[-3:]
            t0 = tm.vehicle_time_s()
            assert await until(pilot, lambda: tm.vehicle_time_s() > t0 + 2, 10, tm)
            await keys(pilot, "x")
            assert await until(pilot, lambda: not tm.armed, 10, tm)

            await keys(pilot, "f4")
            assert await until(pilot, lambda: isinstance(app.screen, LogsScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.listed, 10, tm)
            assert len(screen.entries) == 1
            entry = next(iter(screen.entries.values()))
            await pilot.pause(0.2)
            text = screen_text(app)
            assert human_size(entry.size) in text and "Enter downloads" in text, text

            await keys(pilot, "enter")
            assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
            await keys(pilot, "end", "ctrl+u")
            await type_text(pilot, str(target))
            await keys(pilot, "enter")
            assert await until(pilot, lambda: screen.last_result is not None, 30, tm)
            await pilot.pause(0.2)
            text = screen_text(app)
            assert f"✓ log {entry.id}" in text and "100%" in text, text
            svg = screenshot(app, tmp_path / "logs.svg")
            assert "100%" in svg

            onboard = [p for p in (sitl.state_dir / "logs").iterdir() if p.suffix.lower() == ".bin"]
            assert len(onboard) == 1
            assert target.read_bytes() == onboard[0].read_bytes()

            await keys(pilot, "ctrl+e")
            assert await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5)
            await keys(pilot, "y")
            assert await until(pilot, lambda: screen.listed and not screen.entries, 15, tm)
            assert "no logs on the vehicle" in screen_text(app)

    run(body())
