"""The whole autotune from the tuning screen (``A``) against a real hexa-sitl, over the
UI's own connection: its stages shown as it goes, the gains at the end those the vehicle
reads back; and a stop in the campaign's flight that lands the vehicle."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from test_tui_support import (
    SIZE,
    address_of,
    connected,
    keys,
    screen_text,
    type_text,
    until,
)

from hexagcs.autopilots.hexa_sitl import HexaSitl
from hexagcs.tui.app import HexaApp
from hexagcs.tui.autotunerun import STAGES, default_mission_path, flight_line
from hexagcs.tui.screens.dialogs import PromptScreen
from hexagcs.tui.screens.tuning import TuningScreen

SMOKE = Path(__file__).resolve().parent.parent / "missions" / "smoke.toml"
SPEEDUP = 20


async def _start(pilot, app, mission: Path):
    """On the tuning screen, ``A``, the proposed mission replaced by ``mission``, Enter;
    the screen, its gains before and the autotune run."""
    await connected(pilot)
    await keys(pilot, "f6")
    assert await until(pilot, lambda: isinstance(app.screen, TuningScreen), 5)
    screen = app.screen
    assert await until(pilot, lambda: screen.table is not None, 30), screen_text(app)
    before = dict(screen.table.values())
    await keys(pilot, "A")
    assert await until(pilot, lambda: isinstance(app.screen, PromptScreen), 5)
    await keys(pilot, "end", "ctrl+u")
    await type_text(pilot, str(mission))
    await keys(pilot, "enter")
    assert await until(pilot, lambda: screen.autotune is not None, 5), screen.result_text()
    return screen, before, screen.autotune


def test_the_proposed_mission_is_the_profiles_unless_the_campaign_screen_flew_one():
    app = HexaApp(missions_dir="somewhere")
    assert default_mission_path(app, HexaSitl()) == Path("somewhere/linear_sim.toml")
    app.picked_mission = Path("mine.toml")
    assert default_mission_path(app, HexaSitl()) == Path("mine.toml")


@pytest.mark.timeout(300)
def test_autotune_from_the_tuning_screen(start_sitl, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # runs/ is written in the working directory
    sitl = start_sitl(speedup=SPEEDUP)
    app = HexaApp(address_of(sitl))
    seen: list[str] = []

    async def body():
        async with app.run_test(size=SIZE) as pilot:
            screen, before, run_ = await _start(pilot, app, SMOKE)
            tm = app.vehicle.telemetry
            # The keys leave the sticks to the runner while it runs.
            assert await until(pilot, lambda: not app.rc_active, 10)
            assert app.campaign_worker is run_

            def shown() -> bool:
                text = screen_text(app)
                for line in text.splitlines():
                    if "autotune smoke [" in line and line not in seen:
                        seen.append(line.strip())
                if run_.flight.startswith("manoeuvre 1/2") and run_.flight not in seen:
                    seen.append(run_.flight)
                return not run_.is_running

            assert await until(pilot, shown, 240, tm), (run_.log, screen.result_text())
            assert run_.error == "" and run_.summary is not None, (run_.error, run_.log)
            await pilot.pause(0.3)
            text = screen_text(app)
            assert app.rc_active and app.campaign_worker is None
            return before, dict(screen.table.values()), run_, text, screen.table

    before, after, run_, text, table = asyncio.run(body())
    # Every stage, in order, announced and drawn.
    stages = [line.split(":")[0] for line in run_.log]
    assert [s for s in dict.fromkeys(stages)] == list(STAGES), run_.log
    assert any("[1/5] campaign" in x for x in seen) and any("[5/5] verification" in x for x in seen)
    assert any(x.startswith("manoeuvre 1/2 roll_chirp") for x in seen), seen
    roll = run_.summary["axes"]["roll"]
    verdict = roll["design_vs_flight"]["verdict"]
    # In plain words: tuned, and what the verification flight found.
    assert "✓ autotune smoke: roll tuned, read back" in text, text
    assert "autotune roll: rise" in text and verdict[:25] in text, (verdict, text)
    assert "[5/5]" not in text  # the stages make way for the verdict
    # The gains shown are the vehicle's, read back over a connection of the test's own,
    # and the autotune's (the roll rate gains moved).
    client = sitl.client()
    for name, value in after.items():
        got = client.param_get(name).param_value
        assert abs(got - value) <= 1e-5 * max(1.0, abs(value)), name
        assert not table.by_name(name).pending, name
    for name, value in roll["params"].items():
        # on the vehicle, and shown where the screen has the parameter (the rate gains)
        assert abs(client.param_get(name).param_value - value) <= 1e-5 * max(1.0, value), name
        if name in after:
            assert abs(after[name] - value) <= 1e-5 * max(1.0, abs(value)), name
    assert {"ATC_RAT_RLL_P", "ATC_RAT_RLL_I", "ATC_RAT_RLL_D"} <= set(roll["params"])
    assert after["ATC_RAT_RLL_P"] != before["ATC_RAT_RLL_P"]
    summary = json.loads((run_.out / "autotune.json").read_text())
    assert summary["axes"]["roll"]["verified"]["rise_s"] > 0


def test_flight_line_counts_the_manoeuvres():
    from hexagcs.campaigns.runner import Progress

    p = Progress("manoeuvre", "roll_chirp", 3.0, 12.0, "SYSID", True, 2.0, number=1, count=2)
    assert flight_line(p).startswith("manoeuvre 1/2 roll_chirp 3.0/12 s | SYSID armed")


def test_escape_in_the_campaign_lands_and_changes_no_gain(start_sitl, tmp_path, monkeypatch):
    """Escape while the campaign's chirp flies: the runner levels and lands the vehicle,
    nothing is identified or uploaded, the gains are those from before."""
    monkeypatch.chdir(tmp_path)
    # A chirp long enough that the key surely comes while it flies, however loaded the
    # machine (the quit test of the campaign screen does the same).
    long_chirp = tmp_path / "smoke_long.toml"
    long_chirp.write_text(
        SMOKE.read_text().replace('name = "smoke"', 'name = "smoke_long"')
        .replace("duration_s = 12", "duration_s = 300")
    )  # fmt: skip
    sitl = start_sitl(speedup=5)
    app = HexaApp(address_of(sitl))

    async def body():
        async with app.run_test(size=SIZE) as pilot:
            screen, before, run_ = await _start(pilot, app, long_chirp)
            tm = app.vehicle.telemetry
            flying = await until(pilot, lambda: run_.flight.startswith("manoeuvre 1/2"), 60, tm)
            assert flying, (run_.log, run_.flight, screen.result_text())
            await keys(pilot, "escape")
            assert await until(pilot, lambda: not run_.is_running, 60, tm), run_.flight
            assert not tm.armed
            return before, dict(screen.table.values()), run_, screen.result_text()

    before, after, run_, result = asyncio.run(body())
    assert run_.summary is None and "interrupted" in run_.error, run_.error
    assert [x.split(":")[0] for x in run_.log] == ["campaign"], run_.log
    assert "✗ autotune smoke_long" in result, result
    assert after == before
    client = sitl.client()
    for name, value in before.items():
        assert abs(client.param_get(name).param_value - value) <= 1e-6 * max(1, value), name


def test_a_stop_on_the_ground_takes_effect_at_the_next_stage(tmp_path):
    """Identifying (processes at work, the vehicle on the ground), a stop waits for the
    stage to end: the axes still report, the design does not begin."""
    from hexagcs.campaigns.mission import load_mission
    from hexagcs.tui.autotunerun import AutotuneRun, AutotuneStopped

    run_ = AutotuneRun(load_mission(SMOKE), tmp_path)
    run_.on_stage("campaign", "smoke")
    run_.on_stage("identification", "1 datasets")
    run_.cancel()  # no worker is cancelled on the ground
    assert run_.stop_asked and "stopping before the next stage" in run_.lines()[2]
    run_.on_stage("identification", "roll: arx, gains designed")
    with pytest.raises(AutotuneStopped, match="before the design"):
        run_.on_stage("design", "robust check")
    assert run_.stage == "identification"
