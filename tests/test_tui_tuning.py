"""Tuning screen against a real hexa-sitl: nudge, lock, type, upload with read-back,
revert, save, export.

The vehicle's values are read by a second ground station (a pymavlink client), not
through the UI's own cache.
"""

from __future__ import annotations

import csv
import math

import pytest
from test_tui_support import SIZE, address_of, connected, keys, run, screen_text, type_text, until

from hexagcs.autopilots.arducopter import ArduCopter
from hexagcs.autopilots.hexa_sitl import HexaSitl
from hexagcs.paramfile import load
from hexagcs.tui.app import HexaApp
from hexagcs.tui.gaintable import GainTable, gain_names
from hexagcs.tui.screens.dialogs import PromptScreen
from hexagcs.tui.screens.tuning import TuningScreen
from hexagcs.tui.widgets.gains import format_gain

SPEEDUP = 5


def _table(profile, values):
    names = [(a, *n) for a in ("roll", "pitch", "yaw") for n in gain_names(profile, a)]
    return GainTable.from_values(names, values)


def test_gain_names_come_from_the_profile():
    hexa = gain_names(HexaSitl(), "roll")
    assert ("rate", "p", "ATC_RAT_RLL_P") in hexa and ("angle", "p", "ATC_ANG_RLL_P") in hexa
    assert [n for n in gain_names(HexaSitl(), "yaw") if n[0] == "angle"] == []
    ardu = dict(((loop, t), n) for loop, t, n in gain_names(ArduCopter(), "yaw"))
    assert ardu[("rate", "ff")] == "ATC_RAT_YAW_FF" and ardu[("angle", "p")] == "ATC_ANG_YAW_P"
    assert ArduCopter().rate_limit_dps("pitch", {"ATC_RATE_P_MAX": 0.0}) == math.inf
    assert HexaSitl().rate_limit_dps("yaw", {"ATC_YRATE_MAX": 90.0}) == 90.0
    assert math.isnan(HexaSitl().rate_limit_dps("roll", {}))


def test_gain_table_lock_step_revert():
    values = {"ATC_RAT_RLL_P": 0.2, "ATC_RAT_PIT_P": 0.3, "ATC_RAT_RLL_I": 0.0,
              "ATC_RAT_PIT_I": 0.0, "ATC_ANG_RLL_P": 4.0}  # fmt: skip
    t = _table(HexaSitl(), values)
    roll_p, pitch_p = t.find("roll", ("rate", "p")), t.find("pitch", ("rate", "p"))
    t.nudge(roll_p, +1)
    assert roll_p.value == pytest.approx(0.21) and pitch_p.value == 0.3
    t.locked = True
    t.nudge(roll_p, +1)  # 0.21 → 0.22: pitch by the same factor
    assert roll_p.value == pytest.approx(0.22)
    assert pitch_p.value == pytest.approx(0.3 * 0.22 / 0.21)
    with pytest.raises(ValueError, match="opened at 0"):
        t.nudge(t.find("roll", ("rate", "i")), +1)
    t.set_value(t.find("roll", ("rate", "i")), 0.05)  # old 0: the partner gets the value
    assert t.find("pitch", ("rate", "i")).value == 0.05
    with pytest.raises(ValueError):
        t.set_value(roll_p, -1.0)
    assert set(t.pending()) == {"ATC_RAT_RLL_P", "ATC_RAT_PIT_P", "ATC_RAT_RLL_I", "ATC_RAT_PIT_I"}
    assert t.cycle_step() == 0.1
    t.revert()
    assert t.pending() == {} and roll_p.value == 0.2


def _read(sitl, *names):
    client = sitl.client()
    try:
        return {n: client.param_get(n).param_value for n in names}
    finally:
        client.close()


async def _prompt(pilot, text: str) -> None:
    app = pilot.app
    assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
    await keys(pilot, "end", "ctrl+u")
    await type_text(pilot, text)
    await keys(pilot, "enter")
    assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)


def test_tuning_screen(start_sitl, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sitl = start_sitl(speedup=SPEEDUP)
    opened = _read(sitl, "ATC_RAT_RLL_P", "ATC_RAT_PIT_P", "ATC_ANG_RLL_P", "ATC_RAT_RLL_D")
    app = HexaApp(address_of(sitl))
    f32 = {"rel": 1e-6}

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            await keys(pilot, "f6")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
            t = screen.table
            roll_p = t.by_name("ATC_RAT_RLL_P")
            pitch_p = t.by_name("ATC_RAT_PIT_P")
            assert roll_p.opened == pytest.approx(opened["ATC_RAT_RLL_P"], **f32)
            await pilot.pause(0.3)
            text = screen_text(app)
            for fragment in ("ROLL", "ATC_RAT_RLL_P", "ATC_RAT_RLL_D", "ATC_ANG_RLL_P",
                             "rate limit", "roll 100°/s", "yaw 100°/s"):  # fmt: skip
                assert fragment in text, (fragment, text)

            # +: the selected gain (roll rate P) up by one step of 5 %; pitch stays.
            await keys(pilot, "+")
            assert roll_p.value == pytest.approx(1.05 * roll_p.opened)
            assert pitch_p.value == pitch_p.opened
            # Locked, roll and pitch move by the same factor; the step is now 10 %.
            await keys(pilot, "l", "s", "+")
            assert roll_p.value == pytest.approx(1.15 * roll_p.opened)
            assert pitch_p.value == pytest.approx(pitch_p.opened * 1.15 / 1.05)
            # A typed value on the angle loop (the last row of roll's gains).
            await keys(pilot, "up", "enter")
            await _prompt(pilot, "5.5")
            assert t.by_name("ATC_ANG_RLL_P").value == 5.5
            assert t.by_name("ATC_ANG_PIT_P").value == pytest.approx(
                t.by_name("ATC_ANG_PIT_P").opened * 5.5 / opened["ATC_ANG_RLL_P"]
            )
            await pilot.pause(0.2)
            assert "ATC_ANG_RLL_P 5.5  ATC_ANG_PIT_P" in screen_text(app)  # both said

            # Upload: set, then read back from the vehicle.
            want = t.pending()
            assert set(want) == {"ATC_RAT_RLL_P", "ATC_RAT_PIT_P", "ATC_ANG_RLL_P", "ATC_ANG_PIT_P"}
            await keys(pilot, "ctrl+u")
            assert await until(pilot, lambda: "read back" in screen.result_text(), 60), (
                screen.result_text()
            )
            assert "✓ upload: 4 set" in screen.result_text()
            assert t.pending() == {}
            got = _read(sitl, *want)
            for name, value in want.items():
                assert got[name] == pytest.approx(value, **f32), name
                assert t.by_name(name).vehicle == pytest.approx(value, **f32)

            # Export: the screenshot and the gains as shown.
            await keys(pilot, "f8")
            assert await until(pilot, lambda: len(app.last_export) == 2, 5)
            svg, gains_csv = app.last_export
            assert svg.suffix == ".svg" and svg.name.startswith("tuning-")
            picture = svg.read_text()
            assert "ATC_RAT_RLL_P" in picture and format_gain(roll_p.value) in picture
            rows = list(csv.DictReader(gains_csv.open()))
            assert [r["parameter"] for r in rows] == [g.name for g in t.gains]
            shown = {r["parameter"]: float(r["value"]) for r in rows}
            assert shown == pytest.approx(t.values(), **f32)
            assert float(rows[0]["vehicle"]) == pytest.approx(got[rows[0]["parameter"]], **f32)

            # Save: a .param file of every gain shown.
            path = tmp_path / "tuned.param"
            await keys(pilot, "ctrl+s")
            await _prompt(pilot, str(path))
            assert await until(pilot, lambda: path.exists(), 5)
            assert load(path) == pytest.approx(t.values(), **f32)

            # Revert: the opened gains, on the screen and on the vehicle.
            await keys(pilot, "ctrl+r")
            assert await until(pilot, lambda: "✓ revert: 4 set" in screen.result_text(), 60), (
                screen.result_text()
            )
            assert all(g.value == g.opened for g in t.gains)
            back = _read(sitl, *want)
            for name in want:
                assert back[name] == pytest.approx(t.by_name(name).opened, **f32), name

    run(body())


def test_tuning_screen_arducopter(start_arducopter):
    """The same screen on ArduCopter: its names (FF, yaw angle P, ATC_RATE_*_MAX), a
    nudge uploaded and read back."""
    ac = start_arducopter()
    app = HexaApp(ac.address)

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, 120)
            await keys(pilot, "f6")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.table is not None, 60), screen_text(app)
            t = screen.table
            for name in ("ATC_RAT_RLL_FF", "ATC_ANG_RLL_P", "ATC_RAT_YAW_D", "ATC_ANG_YAW_P"):
                assert t.by_name(name) is not None, (name, screen.result_text())
            assert all(not math.isnan(screen.limits[a]) for a in ("roll", "pitch", "yaw"))
            await pilot.pause(0.3)
            assert "ATC_RAT_RLL_FF" in screen_text(app)
            roll_p = t.by_name("ATC_RAT_RLL_P")
            await keys(pilot, "+")
            assert roll_p.value == pytest.approx(1.05 * roll_p.opened)
            await keys(pilot, "ctrl+u")
            assert await until(pilot, lambda: "read back" in screen.result_text(), 60), (
                screen.result_text()
            )
            assert "✓ upload: 1 set" in screen.result_text()
            got = await app.vehicle.param.get("ATC_RAT_RLL_P")
            assert got == pytest.approx(roll_p.value, rel=1e-6)

    run(body())


def test_tuning_screen_px4(tmp_path):
    """The same screen on PX4: its names (K, FF, the attitude P, MC_*RATE_MAX), a nudge
    uploaded and read back, in PX4's float form."""
    from px4 import Px4Sitl, require_launcher

    require_launcher()
    px4 = Px4Sitl(tmp_path / "px4")
    try:
        px4.wait_estimator()
        app = HexaApp(px4.address)

        async def body() -> None:
            async with app.run_test(size=SIZE) as pilot:
                await connected(pilot, 120)
                await keys(pilot, "f6")
                assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
                screen = app.screen
                assert await until(pilot, lambda: screen.table is not None, 60), screen_text(app)
                t = screen.table
                for name in ("MC_ROLLRATE_K", "MC_ROLLRATE_FF", "MC_ROLL_P", "MC_YAWRATE_D"):
                    assert t.by_name(name) is not None, (name, screen.result_text())
                assert screen.limits["roll"] == pytest.approx(220.0)  # PX4's default
                roll_p = t.by_name("MC_ROLLRATE_P")
                await keys(pilot, "+")
                assert roll_p.value == pytest.approx(1.05 * roll_p.opened)
                await keys(pilot, "ctrl+u")
                assert await until(pilot, lambda: "read back" in screen.result_text(), 60), (
                    screen.result_text()
                )
                assert "✓ upload: 1 set" in screen.result_text()
                got = await app.vehicle.param.get("MC_ROLLRATE_P")
                assert got == pytest.approx(roll_p.value, rel=1e-6)
                # The step test reads DataFlash logs: refused on PX4, and nothing flies.
                await keys(pilot, "t")
                assert await until(pilot, lambda: "✗" in screen.result_text(), 10), (
                    screen.result_text()
                )
                assert "ULog" in screen.result_text()
                assert not app.vehicle.telemetry.armed

        run(body())
    finally:
        px4.stop()
