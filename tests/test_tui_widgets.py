"""Widgets and screens without a vehicle: drawing logic, help, screen switching while the
connection is still being made (the UI never waits for the network)."""

from __future__ import annotations

import math

from test_tui_support import SIZE, keys, run, screen_text, until

from hexagcs.tui.app import HexaApp
from hexagcs.tui.history import AttitudeHistory
from hexagcs.tui.screens.campaign import CampaignScreen
from hexagcs.tui.screens.flight import FlightScreen
from hexagcs.tui.screens.help import HelpScreen
from hexagcs.tui.screens.logs import LogsScreen
from hexagcs.tui.screens.params import ParamsScreen
from hexagcs.tui.widgets.horizon import PITCH_RANGE_DEG, horizon_cells
from hexagcs.tui.widgets.linkstatus import link_style
from hexagcs.tui.widgets.motors import bar_column
from hexagcs.tui.widgets.plots import thin
from hexagcs.tui.widgets.sticks import gimbal


def _sky_rows(cells, x):
    """Half-rows of sky in column ``x``."""
    return sum(u + lo for u, lo in (row[x] for row in cells))


def test_horizon_level_pitch_and_bank():
    w, h = 21, 8
    level = horizon_cells(w, h, 0.0, 0.0)
    assert all(_sky_rows(level, x) == h for x in range(w))  # half sky, half ground
    up = horizon_cells(w, h, 0.0, math.radians(PITCH_RANGE_DEG / 2))
    assert _sky_rows(up, w // 2) == h + h // 2  # nose up: the horizon sinks
    bank = horizon_cells(w, h, math.radians(20), 0.0)
    # Banked right the horizon rises on the right: less sky there than on the left.
    assert _sky_rows(bank, w - 1) < _sky_rows(bank, w // 2) < _sky_rows(bank, 0)


def test_gimbal_marker():
    def marker(x, y):
        rows = gimbal(7, 5, x, y)
        return next(
            (i, j) for j, row in enumerate(rows) for i, (c, _) in enumerate(row) if c == "●"
        )

    assert marker(0, 0) == (3, 2)
    assert marker(1, 1) == (5, 1)  # right and up, inside the frame
    assert marker(-1, -1) == (1, 3)


def test_bars_and_thinning():
    assert bar_column(0.0, 3) == [" ", " ", " "]
    assert bar_column(1.0, 3) == ["█", "█", "█"]
    assert bar_column(0.5, 2) == [" ", "█"]
    t = list(range(1000))
    tt, vv = thin(t, t, 100)
    assert len(tt) <= 100 and tt[-1] == 999 and vv == tt


def test_link_style_and_history():
    assert link_style(math.inf)[0] == "NO LINK"
    assert link_style(0.3)[0] == "LINK"
    assert link_style(3.0)[0] == "STALE"
    assert link_style(30.0)[0] == "LOST"

    class Msg:
        def __init__(self, t, **kw):
            self.time_boot_ms = t
            self.__dict__.update(kw)

        def get_type(self):
            return "ATTITUDE"

    hist = AttitudeHistory()
    for i in range(100):
        hist.on_message(Msg(i * 100, roll=0.1, pitch=0, yaw=0, rollspeed=0, pitchspeed=0,
                            yawspeed=0))  # fmt: skip
    times, values = hist.window("roll", 2.0)
    assert times[-1] == 0.0 and times[0] >= -2.0 and len(times) == 21
    assert values[0] == math.degrees(0.1)


def test_screens_and_help_while_connecting():
    # Nobody listens on this port: the connection stays pending while the UI works.
    app = HexaApp("udpout:127.0.0.1:9", stream_rates=False)

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.2)
            assert isinstance(app.screen, FlightScreen)
            text = screen_text(app)
            assert "connecting to udpout:127.0.0.1:9" in text
            assert "r Arm" in text and "f1 Help" in text and "^q Quit" in text
            # Keys still move the sticks before there is a vehicle (nothing is sent).
            await keys(pilot, "w", "w", "left")
            assert app.transmitter.throttle == 0.1
            await pilot.pause(0.15)
            assert "T 10%" in screen_text(app)
            await keys(pilot, "r")
            assert await until(pilot, lambda: "arm: no vehicle" in screen_text(app), 3)

            for key, kind, fragment in (
                ("f3", ParamsScreen, "^s Save"),
                ("f4", LogsScreen, "^e Erase all"),
                ("f5", CampaignScreen, "^x Abort"),
                ("f2", FlightScreen, "LAND!"),
            ):
                await keys(pilot, key)
                assert await until(pilot, lambda k=kind: isinstance(app.screen, k), 5)
                assert await until(pilot, lambda f=fragment: f in screen_text(app), 5)
                assert "connecting" in screen_text(app)

            await keys(pilot, "f1")
            assert await until(pilot, lambda: isinstance(app.screen, HelpScreen), 5)
            assert await until(pilot, lambda: "emergency" in screen_text(app), 5)
            assert "STABILIZE" in screen_text(app)
            await keys(pilot, "escape")
            assert await until(pilot, lambda: isinstance(app.screen, FlightScreen), 5)

    run(body())
