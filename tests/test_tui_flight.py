"""Flight screen against a real hexa-sitl: keys move the sticks, the sticks fly the vehicle.

One flight: ALT_HOLD, arm, climb on the throttle keys, roll on the arrow keys (the RC
override and then the attitude follow, and spring back), a look at the screen, the
emergency key (LAND), and the channels released when the UI exits.
"""

from __future__ import annotations

import math
import time

from test_tui_support import (
    SIZE,
    address_of,
    connected,
    hover_with_keys,
    keys,
    run,
    screen_text,
    screenshot,
    until,
)

from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.flight import FlightScreen
from hexagcs.tui.transmitter import Transmitter

SPEEDUP = 10


class HoldableClock:
    """Wall clock that can stand still, so the sticks' spring-back waits for the test."""

    def __init__(self) -> None:
        self._held_at: float | None = None
        self._lost = 0.0

    def __call__(self) -> float:
        if self._held_at is not None:
            return self._held_at
        return time.monotonic() - self._lost

    def hold(self) -> None:
        self._held_at = self()

    def release(self) -> None:
        assert self._held_at is not None
        self._lost = time.monotonic() - self._held_at
        self._held_at = None


def test_keyboard_flight(start_sitl, tmp_path):
    sitl = start_sitl(speedup=SPEEDUP)
    client = sitl.client()
    # Overrides never time out on their own: only the UI's release can free channel 1.
    assert client.param_set("RC_OVERRIDE_TIME", -1).param_value == -1
    client.close()
    app = HexaApp(address_of(sitl))
    clock = HoldableClock()
    app.transmitter = Transmitter(clock)
    seen: dict[str, object] = {}

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            assert isinstance(app.screen, FlightScreen)
            v = app.vehicle
            tm = v.telemetry
            await hover_with_keys(pilot, app, 1.5)

            # Roll right: auto-repeat every 30 ms for a while. The sticks spring back on
            # the wall clock, 0.12 s after the last press; a loaded machine can stall
            # longer than that between a press and the override it should send, so the
            # spring is held until the vehicle has rolled.
            clock.hold()
            for _ in range(12):
                await keys(pilot, "right", gap=0.03)
                if tm.rc_channels[0] > 1600:
                    break
            assert app.transmitter.sticks()[0] > 0.2 and v.manual.sticks.roll > 0.2
            assert await until(pilot, lambda: tm.rc_channels[0] > 1600, 5, tm), tm.rc_channels[:4]
            for _ in range(15):
                await keys(pilot, "right", gap=0.03)
                if tm.attitude.roll > math.radians(8):
                    break
            assert await until(pilot, lambda: tm.attitude.roll > math.radians(8), 5, tm)
            seen["max_roll"] = math.degrees(tm.attitude.roll)
            clock.release()

            # Keys let go: the stick springs back, the vehicle levels.
            assert await until(pilot, lambda: v.manual.sticks.roll == 0.0, 2)
            assert await until(pilot, lambda: abs(tm.rc_channels[0] - 1500) <= 5, 5, tm)
            assert await until(pilot, lambda: abs(tm.attitude.roll) < math.radians(3), 10, tm)

            # The instruments show all this at 80×24.
            await pilot.pause(0.3)
            text = screen_text(app)
            for fragment in ("LINK", "ALT_HOLD", "ARMED", "roll rate", "pitch rate",
                             "yaw rate", "thr", "Arming motors", "Arm", "LAND!"):  # fmt: skip
                assert fragment in text, (fragment, text)
            await keys(pilot, "g")
            await pilot.pause(0.6)
            assert "roll angle" in screen_text(app)
            svg = screenshot(app, tmp_path / "flight.svg")
            assert svg.startswith("<svg") and "ALT_HOLD" in svg

            # Emergency: sticks centred (throttle mid) and LAND, which lands and disarms.
            await keys(pilot, "right", "space")
            assert v.manual.sticks.roll == 0.0 and v.manual.sticks.throttle == 0.5
            assert await until(pilot, lambda: tm.mode_name == "LAND", 5, tm)
            assert await until(pilot, lambda: not tm.armed, 30, tm)
            assert "EMERGENCY" in screen_text(app)

    run(body())
    assert app.vehicle is None  # closed on exit
    # The UI released the channels on its way out.
    client = sitl.client()
    rc = client.wait("RC_CHANNELS", timeout=5)
    assert rc is not None and rc.chan1_raw == 0, rc
