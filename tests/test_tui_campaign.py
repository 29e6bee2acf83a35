"""Campaign screen against a real hexa-sitl: fly a short mission, identify, tune, upload;
and a flight aborted from the keyboard."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_tui_support import (
    SIZE,
    address_of,
    connected,
    keys,
    run,
    screen_text,
    screenshot,
    until,
)

from hexagcs.tui.app import HexaApp
from hexagcs.tui.screens.campaign import CampaignScreen, find_missions
from hexagcs.tui.screens.dialogs import ConfirmScreen, PromptScreen
from hexagcs.tui.screens.tuning import TuningScreen
from hexagcs.tui.tuning import parse_design

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
#: A roll chirp on the controller output (the plant tuning wants), 40 s of flight.
QUICK = """
[mission]
name = "quick_output"
description = "roll chirp on the controller output"
path = "onboard"
rate_hz = 50
angle_limit_deg = 25
altitude_m = 3
settle_s = 1
gap_s = 1
seed = 2

[[manoeuvre]]
name = "roll_chirp"
axis = "roll"
input = "output"
signal = "chirp"
amplitude = 8
f_start_hz = 0.2
f_stop_hz = 5.0
duration_s = 20
noise = 0.1
filter_hz = 5.0
use = "estimation"

[[manoeuvre]]
name = "roll_doublet"
axis = "roll"
input = "output"
signal = "doublet"
amplitude = 8
pulse_s = 0.5
filter_hz = 5.0
use = "validation"
"""


def _missions(tmp_path: Path, text: str = QUICK) -> Path:
    d = tmp_path / "missions"
    d.mkdir()
    (d / "quick_output.toml").write_text(text)
    return d


def test_missions_listed_and_invalid_ones_explained(tmp_path):
    (tmp_path / "broken.toml").write_text("[mission]\nname = 3\n")
    found = {p.stem: (m, err) for p, m, err in find_missions(tmp_path)}
    assert found["broken"][0] is None and "broken.toml" in found["broken"][1]
    names = [p.stem for p, m, _ in find_missions(MISSIONS) if m is not None]
    assert "smoke" in names


def test_parse_design():
    assert parse_design("-2+4j 3") == (complex(-2, 4), 3.0)
    assert parse_design("-1±2i") == (complex(-1, 2), 3.0)
    assert parse_design("auto 4") == (None, 4.0)


async def _pick(pilot, name: str) -> None:
    """Highlight mission ``name`` and press Enter, then confirm."""
    app = pilot.app
    screen = app.screen
    assert await until(pilot, lambda: bool(screen.missions), 5)
    index = [p.stem for p, _, _ in screen.missions].index(name)
    screen.query_one("#camp-missions").focus()
    await keys(pilot, "home", *["down"] * index, "enter")
    assert await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5)
    await keys(pilot, "y")
    assert await until(pilot, lambda: screen.flying, 5)


# A campaign, its identification, a second design, the hand-over to the tuning screen and a
# verification flight in one test: about 2.5 min on a quiet 2-core machine, over 5 on a
# loaded one.
@pytest.mark.timeout(600)
def test_fly_tune_upload(start_sitl, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # campaigns/ is written in the working directory
    sitl = start_sitl(speedup=20)
    app = HexaApp(address_of(sitl), missions_dir=_missions(tmp_path))
    uploaded: dict[str, float] = {}

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            await keys(pilot, "f5")
            assert await until(pilot, lambda: isinstance(app.screen, CampaignScreen), 5)
            screen = app.screen
            # Every line the phase label shows, kept: at --speedup 20 the chirp's lines
            # last a fraction of a second, which a loaded machine can poll past.
            shown: list[str] = []
            show_result = screen.show_result

            def record(text, *args, **kwargs):
                shown.append(str(text))
                return show_result(text, *args, **kwargs)

            monkeypatch.setattr(screen, "show_result", record)
            await _pick(pilot, "quick_output")
            tm = app.vehicle.telemetry
            # The runner takes the sticks once its worker is under way.
            assert await until(pilot, lambda: not app.rc_active, 5)
            assert await until(pilot, lambda: tm.armed, 20, tm)
            started = await until(
                pilot, lambda: any(x.startswith("roll_chirp") for x in shown), 60, tm
            )
            assert started, (shown[-8:], [n.text for n in app.notes])
            assert await until(pilot, lambda: not screen.flying, 90, tm)
            assert screen.last_result is not None, [n.text for n in app.notes]
            assert screen.last_result.status == "complete"
            assert app.rc_active  # the keys have the sticks again
            assert await until(pilot, lambda: bool(screen.results), 60, cpu=True)
            roll = screen.results[0]
            assert roll.axis == "roll" and roll.gains, roll.error
            assert roll.pole is not None  # chosen as autotune does
            await pilot.pause(0.3)
            text = screen_text(app)
            assert "roll validation" in text and "fit" in text and roll.model in text, text
            await keys(pilot, "v")
            await pilot.pause(0.3)
            assert "rate step" in screen_text(app)
            svg = screenshot(app, tmp_path / "campaign.svg")
            assert "roll" in svg

            # Another design point re-tunes the same model: a pole a tenth slower than
            # the one chosen, with m one larger. (A pole typed far from it can ask for a
            # negative gain, which is refused with why: test_tune_gates.)
            kp_before = roll.kp
            slower = complex(round(0.9 * roll.pole.real, 2), round(0.9 * roll.pole.imag, 2))
            m_new = screen.m + 1.0
            await keys(pilot, "p")
            assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
            typed = f"{slower.real:g}{slower.imag:+g}j {m_new:g}"
            await keys(pilot, "end", "ctrl+u", *typed, "enter")
            assert await until(pilot, lambda: screen.m == m_new, 5)
            assert screen.pole == slower
            again = screen.results[0]
            assert again.kp != kp_before and again.gains, again.warnings

            # Handed over to the tuning screen: the design's gains shown there, not yet on
            # the vehicle, and the design's step drawn.
            await keys(pilot, "ctrl+g")
            assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
            tuning = app.screen
            proposed = screen.results[0].gains
            assert await until(pilot, lambda: "roll" in tuning.designs, 30), screen_text(app)
            # (a negative gain, which a hand-typed pole can give, is not taken: the table
            # keeps the vehicle's value for it)
            known = {n: x for n, x in proposed.items() if tuning.table.by_name(n) is not None}
            assert tuning.table.pending() == {n: x for n, x in known.items() if x >= 0.0}
            for n in (n for n, x in known.items() if x < 0.0):
                assert tuning.table.by_name(n).value >= 0.0, n
            assert "ATC_RAT_RLL_P" in tuning.table.pending()
            await pilot.pause(0.3)
            text = screen_text(app)
            assert "campaign design loaded for roll" in text and "rate step" in text, text
            # Verified as autotune ends: the design's gains uploaded and read back, its
            # step flown, drawn beside what the design and the model with the gains shown
            # foretell for it, and judged against the design in words.
            tuning.tests_dir = tmp_path / "steps"
            await keys(pilot, "v")
            # (the flight, its log and the predictions: about 10 s alone, over a minute
            # beside the whole suite on two cores)
            assert await until(pilot, lambda: "roll" in tuning.verdicts, 180, tm), (
                tuning.result_text()
            )
            assert not tuning.table.pending()  # the vehicle has the design's gains
            verdict = tuning.verdicts["roll"]["verdict"]
            assert verdict.startswith(("flown as designed", "the flight differs")), verdict
            assert verdict in tuning.result_text().replace("\n", " ") or verdict[:40] in (
                tuning.result_text()
            )
            flown = tuning.tests["roll"][-1]
            design = tuning.designs["roll"]
            pred = tuning.predictions(flown, design)
            assert set(pred) == {"design", "model, gains shown"}, pred
            # The model flown with the design's gains is the design's check as flown.
            size = float(np.median(flown.ref[np.abs(flown.ref) > 0.1])) - flown.y[0]
            as_checked = np.interp(flown.t, design.check.t, design.check.y_flown)
            got = (pred["model, gains shown"] - flown.y[0]) / size
            assert np.max(np.abs(got - as_checked)) < 0.05, np.max(np.abs(got - as_checked))
            await keys(pilot, "f5")
            assert await until(pilot, lambda: app.screen is screen, 5)

            await keys(pilot, "ctrl+u")
            assert await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5)
            assert await until(pilot, lambda: "ATC_RAT_RLL_P" in screen_text(app), 5)
            await keys(pilot, "y")
            assert await until(pilot, lambda: screen.uploaded is not None, 20, tm)
            assert screen.uploaded.ok, screen.uploaded.as_dict()
            uploaded.update(screen.results[0].gains)

    run(body())
    manifests = list((tmp_path / "campaigns").glob("quick_output-*/manifest.json"))
    assert len(manifests) == 1 and json.loads(manifests[0].read_text())["status"] == "complete"
    client = sitl.client()
    for name in ("ATC_RAT_RLL_P", "ATC_RAT_RLL_I", "ATC_RAT_RLL_D"):
        got = client.param_get(name).param_value
        assert abs(got - uploaded[name]) <= 1e-5 * max(1.0, abs(uploaded[name])), name


def test_quit_during_a_campaign_lands_first(start_sitl, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # A slower vehicle and a 300 s chirp, so that the quit surely comes while the chirp
    # flies however loaded the machine (at 5x a 20 s chirp is 4 s of wall time, and a
    # busy machine took longer than that to press the keys).
    sitl = start_sitl(speedup=5)
    long_chirp = QUICK.replace("duration_s = 20", "duration_s = 300")
    app = HexaApp(address_of(sitl), missions_dir=_missions(tmp_path, long_chirp))

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            await keys(pilot, "f5")
            assert await until(pilot, lambda: isinstance(app.screen, CampaignScreen), 5)
            screen = app.screen
            await _pick(pilot, "quick_output")
            phase = screen.query_one("#camp-phase")
            tm = app.vehicle.telemetry
            started = await until(
                pilot, lambda: str(phase.render()).startswith("roll_chirp"), 30, tm
            )
            assert started
            # The keyboard does not fight the runner for the sticks.
            await keys(pilot, "f2", "right", "w")
            assert app.transmitter.sticks() == (0.0, 0.0, 0.0, 0.0)
            await keys(pilot, "ctrl+q")
            assert await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5)
            await keys(pilot, "y")
            # The app exits by itself once the runner has landed the vehicle.
            assert await until(pilot, lambda: not app.is_running, 60, tm)

    run(body())
    assert app.vehicle is None
    manifest = json.loads(next((tmp_path / "campaigns").glob("*/manifest.json")).read_text())
    assert manifest["status"] == "interrupted", manifest.get("reason")
    client = sitl.client()
    hb = client.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, 5)
    assert hb is not None and not hb.base_mode & 128  # disarmed (MAV_MODE_FLAG_SAFETY_ARMED)
