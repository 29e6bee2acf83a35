"""Step test from the tuning screen against a real hexa-sitl: a rate step flown with one
key, measured from a stretch of the onboard log fetched by range, equal to the same
stretch of the fully downloaded log."""

from __future__ import annotations

import asyncio
import dataclasses
import json

import numpy as np
import pytest
from test_tui_support import (
    SIZE,
    address_of,
    connected,
    hover_with_keys,
    keys,
    screen_text,
    until,
)

from hexagcs.autopilots.hexa_sitl import HexaSitl
from hexagcs.campaigns.datasets import Window, write_datasets
from hexagcs.errors import UsageError
from hexagcs.logfiles import dataflash
from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.tuning import TuningScreen
from hexagcs.tui.steptest import newest_log
from hexagcs.tune.autotune import verification_mission

SPEEDUP = 5
#: For flying with the keys: the UI streams its sticks in wall time, and the vehicle's
#: radio failsafe (RC_OVERRIDE_TIME, 3 s of vehicle time) lands it when they stop; at 5x
#: a stall of 0.6 s of a loaded UI process is enough, at 2x it takes 1.5 s.
SPEEDUP_KEYS = 2


def test_stitch_keeps_the_records_of_a_stretch(tmp_path):
    """A stretch cut anywhere, after the head's formats, reads as the same records."""
    import os

    src = os.path.join(os.path.dirname(__file__), "data", "arducopter_sitl_systemid.bin")
    raw = open(src, "rb").read()
    full = dataflash.read(src, ["RATE"]).messages["RATE"]
    for cut_at in (len(raw) - 150_001, len(raw) - 77_777):
        log, t0, _ = dataflash.stitch(raw[:20_000], raw[cut_at:])
        (tmp_path / "s.bin").write_bytes(log)
        part = dataflash.read(tmp_path / "s.bin", ["RATE"])
        assert part.bad_bytes == 0 and part.truncated_bytes == 0
        got = part.messages["RATE"]
        # records of different types are not strictly in time order: a little later
        late = got["TimeUS"] * 1e-6 >= t0 + 0.05
        sel = full["TimeUS"] * 1e-6 >= t0 + 0.05
        assert late.sum() == sel.sum() > 100
        for col, v in full.items():
            assert np.array_equal(v[sel], got[col][late]), col


async def _step_from_the_screen(app, tmp_path, timeout: float):
    """Fly a roll step test with the tuning screen's key; the step, the screen's text
    and the newest log downloaded whole afterwards."""
    async with app.run_test(size=SIZE) as pilot:
        await connected(pilot)
        await keys(pilot, "f6")
        assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
        screen = app.screen
        assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
        screen.tests_dir = tmp_path / "steps"
        tm = app.vehicle.telemetry
        await keys(pilot, "t")
        assert await until(pilot, lambda: screen.tests["roll"], timeout, tm=tm), (
            screen.result_text()
        )
        step = screen.tests["roll"][-1]
        await pilot.pause(0.3)
        text = screen_text(app)
        assert "#1 step rise" in text and "overshoot" in text and "settling" in text, text
        assert "roll rate step" in text, text

        # Another axis: its own list; back on roll the test is still listed.
        await keys(pilot, "right")
        await pilot.pause(0.2)
        assert "pitch: no step test yet" in screen_text(app)
        await keys(pilot, "left")
        await pilot.pause(0.2)
        assert "#1 step rise" in screen_text(app)

        entry = await newest_log(app.vehicle)
        full = tmp_path / "full.bin"
        await app.vehicle.logs.download(entry.id, full, entry=entry)
        # A range is those bytes of the log, and only a range within it is asked for.
        a, b = entry.size // 3, entry.size // 3 + 12_345
        assert await app.vehicle.logs.fetch_range(entry, a, b) == full.read_bytes()[a:b]
        with pytest.raises(UsageError, match="not within log"):
            await app.vehicle.logs.fetch_range(entry, 0, entry.size + 1)
    return step, full, entry


def _same_as_the_full_log(step, full, entry, profile, tmp_path, rate_msg: str = "RATE"):
    """The stretch's records and dataset equal those of the full log's same stretch."""
    assert step.log_bytes == entry.size
    assert step.fetched_bytes < 0.5 * entry.size, (step.fetched_bytes, entry.size)
    s0, s1 = step.window_us
    want = dataflash.read(full, [rate_msg]).messages[rate_msg]
    got = dataflash.read(step.log_path, [rate_msg]).messages[rate_msg]
    inw = (want["TimeUS"] >= s0) & (want["TimeUS"] <= s1)
    ing = (got["TimeUS"] >= s0) & (got["TimeUS"] <= s1)
    assert inw.sum() == ing.sum() > 50
    for col, v in want.items():
        assert np.array_equal(v[inw], got[col][ing]), col
    # drawn at the loop rate: one sample per rate-loop record
    assert step.rate_hz == pytest.approx(1e6 / np.median(np.diff(want["TimeUS"][inw])), 1e-2)
    assert np.allclose(np.diff(step.t), 1.0 / step.rate_hz)

    mission = dataclasses.replace(
        verification_mission(["roll"], profile, doublets=False), rate_hz=step.rate_hz
    )
    man = next(m for m in mission.manoeuvres if m.name == "roll_step_up")
    write_datasets(
        full, [Window(man, s0, s1)], mission, tmp_path / "full-datasets",
        profile.output_limit({}), profile.log_signals(),
    )  # fmt: skip
    z = np.load(tmp_path / "full-datasets" / "roll_step_up.npz")
    assert np.array_equal(z["t"], step.t)
    assert np.array_equal(z["y"], step.y) and np.array_equal(z["ref"], step.ref)


def test_step_test_from_the_tuning_screen(start_sitl, tmp_path):
    sitl = start_sitl(speedup=SPEEDUP)
    app = HexaApp(address_of(sitl))
    step, full, entry = asyncio.run(_step_from_the_screen(app, tmp_path, 120))
    assert 0.0 < step.metrics["rise_s"] < 1.0
    assert np.max(np.abs(np.degrees(step.ref))) > 15.0
    _same_as_the_full_log(step, full, entry, HexaSitl(), tmp_path)


async def _from_the_hover(app, tmp_path, timeout: float):
    """Take off with the keys (ALT_HOLD, climb, mid stick), then a roll step and a roll
    doublet from the tuning screen; the log as served after them, while still armed."""
    async with app.run_test(size=SIZE) as pilot:
        await connected(pilot)
        v = app.vehicle
        tm = v.telemetry
        await hover_with_keys(pilot, app, 3.0)
        await keys(pilot, "f6")
        assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
        screen = app.screen
        assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
        screen.tests_dir = tmp_path / "steps"
        logs_before = len(await v.logs.list())
        for key, n in (("t", 1), ("b", 2)):
            await keys(pilot, key)
            assert await until(pilot, lambda n=n: len(screen.tests["roll"]) == n, timeout, tm=tm), (
                screen.result_text()
            )
            # Still hovering where it was, in the hover's mode, on the same log.
            said = [x.text for x in list(tm.messages)[-6:]]
            assert tm.armed and tm.mode_name == "ALT_HOLD" and tm.altitude > 2.0, said
        await pilot.pause(0.3)
        text = screen_text(app)
        assert "#2 doublet rise" in text and "#1 step rise" in text and "peak ×" in text, text
        assert "roll rate doublet" in text, text
        entries = await v.logs.list()
        assert len(entries) == logs_before and tm.armed
        entry = entries[-1]
        full = tmp_path / "full.bin"
        await v.logs.download(entry.id, full, entry=entry, method="log")
    return screen.tests["roll"], full, entry


def test_step_and_doublet_from_a_hover_without_landing(start_sitl, tmp_path):
    """From a hover the keys hold, ``t`` and ``b`` fly without a take-off or a landing,
    and the stretch fetched while armed is the log's own."""
    sitl = start_sitl(speedup=SPEEDUP_KEYS)
    app = HexaApp(address_of(sitl))
    (step, doublet), full, entry = asyncio.run(_from_the_hover(app, tmp_path, 60))
    assert step.from_hover and doublet.from_hover
    assert step.kind == "step" and doublet.kind == "doublet"
    assert 0.0 < step.metrics["rise_s"] < 1.0
    assert 0.0 < doublet.metrics["rise_s"] < 1.0 and 0.5 < doublet.metrics["peak_ratio"] < 2.0
    # the doublet's set-point reverses: both signs, each about the amplitude
    assert np.degrees(doublet.ref.max()) > 15.0 and np.degrees(doublet.ref.min()) < -15.0
    s0, s1 = step.window_us
    got = dataflash.read(step.log_path, ["RATE"]).messages["RATE"]
    want = dataflash.read(full, ["RATE"]).messages["RATE"]
    inw = (want["TimeUS"] >= s0) & (want["TimeUS"] <= s1)
    ing = (got["TimeUS"] >= s0) & (got["TimeUS"] <= s1)
    assert inw.sum() == ing.sum() > 50
    for col, v in want.items():
        assert np.array_equal(v[inw], got[col][ing]), col


def test_from_a_hover_it_lands_first_where_the_log_is_not_served_armed(
    start_sitl, tmp_path, monkeypatch
):
    """An autopilot that serves no log while armed (ArduCopter's AP_Logger): the step is
    flown from the hover, then the vehicle lands and the stretch is fetched on the ground."""
    monkeypatch.setattr(HexaSitl, "log_served_armed", False)
    sitl = start_sitl(speedup=SPEEDUP_KEYS)
    app = HexaApp(address_of(sitl))
    got = {}

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            tm = app.vehicle.telemetry
            await hover_with_keys(pilot, app, 3.0)
            await keys(pilot, "f6")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
            screen.tests_dir = tmp_path / "steps"
            await keys(pilot, "t")
            assert await until(pilot, lambda: screen.tests["roll"], 90, tm=tm), screen.result_text()
            got["step"], got["armed"] = screen.tests["roll"][-1], tm.armed
            got["rc"] = app.rc_active  # the keys have the sticks again

    asyncio.run(body())
    step = got["step"]
    assert step.from_hover and not got["armed"] and got["rc"]
    assert 0.0 < step.metrics["rise_s"] < 1.0, step.metrics
    manifest = json.loads((step.log_path.parent / "manifest.json").read_text())
    assert not manifest.get("restore"), manifest.get("restore")  # put back on the ground


def test_armed_outside_a_hover_mode_is_refused_with_what_to_do(start_sitl, tmp_path):
    """Armed in STABILIZE the step test neither takes off nor flies: it says which modes
    it flies from."""
    sitl = start_sitl(speedup=SPEEDUP_KEYS)
    app = HexaApp(address_of(sitl))

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            tm = app.vehicle.telemetry
            await keys(pilot, "f6")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
            await keys(pilot, "f2", "1", "z", "r")
            assert await until(pilot, lambda: tm.armed and tm.mode_name == "STABILIZE", 10, tm)
            await keys(pilot, "f6", "t")
            assert await until(pilot, lambda: "flies from a hover" in screen.result_text(), 5)
            assert "ALT_HOLD or LOITER" in screen.result_text()
            assert not screen.busy and tm.mode_name == "STABILIZE"
            await keys(pilot, "f2", "x")

    asyncio.run(body())
