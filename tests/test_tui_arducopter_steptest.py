"""The tuning screen's step test on a real ArduCopter SITL (``HEXAGCS_ARDUCOPTER``), which
speaks first to the ground station's ``udpin`` port: the flight goes over the UI's own
connection (a second one could not bind that port), and the step is read from the
stretch of ArduCopter's log fetched after the landing (it serves no log while armed):
a small share of the log although ArduCopter writes the formats of many messages tens of
kilobytes into it, and the same records as the whole log downloaded afterwards."""

from __future__ import annotations

import math

import numpy as np
from arducopter import MANUAL_THROTTLE_SPEEDUP
from test_tui_steptest import _same_as_the_full_log
from test_tui_support import SIZE, connected, keys, run, screen_text, until

from hexagcs.autopilots.arducopter import ArduCopter
from hexagcs.logfiles import dataflash
from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.tuning import TuningScreen
from hexagcs.tui.steptest import newest_log

#: Share of the log the step's stretch may fetch: the stretch itself (the step and a few
#: seconds around it) and the formats written after the head. The whole flight's log,
#: take-off to landing, is some 5 MB at ArduCopter's 400 Hz.
FETCHED_SHARE = 0.25


def test_step_test_on_arducopter_over_the_uis_connection(start_arducopter, tmp_path):
    sitl = start_arducopter(speedup=MANUAL_THROTTLE_SPEEDUP)  # the steps fly in ACRO
    assert sitl.address.startswith("udpin:")
    app = HexaApp(sitl.address)
    got = {}

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            v = app.vehicle
            assert isinstance(v.profile, ArduCopter) and not v.profile.log_served_armed
            await keys(pilot, "f6")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            screen = app.screen
            assert await until(pilot, lambda: screen.table is not None, 60), screen_text(app)
            screen.tests_dir = tmp_path / "steps"
            await keys(pilot, "t")
            assert await until(pilot, lambda: screen.tests["roll"], 120, tm=v.telemetry), (
                screen.result_text()
            )
            await pilot.pause(0.3)
            assert "#1 step rise" in screen_text(app)
            got["step"] = screen.tests["roll"][-1]
            got["armed"] = v.telemetry.armed
            got["linked"] = app.vehicle is v  # the UI kept its connection throughout
            entry = await newest_log(v)
            full = tmp_path / "full.bin"
            await v.logs.download(entry.id, full, entry=entry)
            got["full"], got["entry"] = full, entry

    run(body())
    step = got["step"]
    assert got["linked"] and not got["armed"] and not step.from_hover
    assert 0.0 < step.metrics["rise_s"] < 1.0, step.metrics
    assert np.max(np.abs(np.degrees(step.ref))) > 15.0
    assert step.rate_hz >= 300  # ArduCopter's RATE records at its loop rate
    # The stretch covers the whole step window, and holds there every record the whole log
    # holds (_same_as_the_full_log, below). The SITL's own log is not always whole at its
    # loop rate: it drops records at times (holes of 10-40 ms, 10-15 % of a step's window,
    # seen at load 1), which the step's measurement reports as its log gap.
    s0, s1 = step.window_us
    rate = dataflash.read(step.log_path, ["RATE"]).messages["RATE"]["TimeUS"].astype(np.int64)
    assert rate.min() <= s0 and rate.max() >= s1
    inside = rate[(rate >= s0) & (rate <= s1)]
    assert inside.size > 0.5 * (s1 - s0) * 1e-6 * step.rate_hz
    assert math.isfinite(step.metrics["log_gap_s"]) and step.metrics["log_gap_s"] >= 0.0
    # A small share of the log, and its records and dataset those of the whole log.
    print(f"fetched {step.fetched_bytes} of {step.log_bytes} bytes in {step.fetch_s:.2f} s")
    assert step.fetched_bytes < FETCHED_SHARE * step.log_bytes, (step.fetched_bytes, step.log_bytes)
    _same_as_the_full_log(step, got["full"], got["entry"], ArduCopter(), tmp_path)
