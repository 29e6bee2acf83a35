"""The robust check takes the loop model from the profile of the campaign it checks: gains
that another autopilot's controller mapped are refused before any flight, whatever their
parameters are called, and the gate before upload does not run for them."""

from __future__ import annotations

import json

import pytest

from hexagcs.autopilots import ArduCopter, local_vehicle
from hexagcs.autopilots.loops import loop_model
from hexagcs.cli import main
from hexagcs.errors import UsageError
from hexagcs.robust import gains as robust_gains
from hexagcs.robust.gate import robust_gate
from hexagcs.tune.autotune import robust_check

#: Roll gains by names hexa-sitl and ArduCopter share (ATC_RAT_RLL_*), each within
#: hexa-sitl's ranges: the names alone cannot tell whose controller they are for.
SHARED_NAMES = {"ATC_RAT_RLL_P": 0.135, "ATC_RAT_RLL_I": 0.135, "ATC_RAT_RLL_D": 0.0036}


def _autotune_dir(tmp_path, profile: str):
    d = tmp_path / profile
    (d / "campaign").mkdir(parents=True)
    (d / "campaign" / "manifest.json").write_text(
        json.dumps({"autopilot": {"profile": profile}, "parameters": {}})
    )
    (d / "gains.param").write_text("".join(f"{k},{v}\n" for k, v in SHARED_NAMES.items()))
    (d / "autotune.json").write_text(
        json.dumps({"axes": {"roll": {"params": SHARED_NAMES, "designed": {"overshoot_pct": 5.0}}}})
    )
    return d


def test_the_simulated_loop_is_the_local_vehicles():
    assert robust_gains.simulated_loop().key == local_vehicle().loop_model().key
    assert robust_gains.flies(local_vehicle().loop_model())
    assert not robust_gains.flies(ArduCopter().loop_model())
    assert not robust_gains.flies(None)


def test_gains_of_an_arducopter_campaign_are_refused_by_its_loop_model(tmp_path, capsys):
    d = _autotune_dir(tmp_path, ArduCopter.key)
    with pytest.raises(UsageError, match="arducopter's rate loop") as err:
        robust_gains.load_gains(d)
    assert str(d) in str(err.value)
    # the command: one line, a usage error, nothing flown
    assert main(["robust", str(d), "--samples", "3", "--jobs", "1"]) == 2
    out = capsys.readouterr()
    assert (
        out.err.count("\n") == 1 and "arducopter's rate loop" in out.err and "HOLD" not in out.out
    )


def test_the_same_gains_of_a_simulated_campaign_are_loaded(tmp_path):
    target = robust_gains.load_gains(_autotune_dir(tmp_path, local_vehicle().key))
    assert {k: target.params[k] for k in SHARED_NAMES} == SHARED_NAMES
    assert target.axes == ("roll",) and target.design_overshoot_pct == {"roll": 5.0}


def test_the_gate_refuses_gains_another_loop_model_mapped():
    with pytest.raises(UsageError, match="arducopter's rate loop"):
        robust_gate({}, {}, lambda ax: [], samples=3, jobs=1, loop_model=ArduCopter().loop_model())


def test_autotunes_gate_does_not_run_for_another_autopilots_loop():
    # hexa-sitl's own parameters, so only the loop model tells them apart
    arducopter = ArduCopter().tuning_loop({})
    assert loop_model(arducopter.autopilot).key == ArduCopter.key
    assert robust_check({}, {}, dict(SHARED_NAMES), arducopter, samples=3) is None
    # with the simulated vehicle's loop the gate runs (nothing tuned: it holds at once)
    own = local_vehicle().tuning_loop({})
    record = robust_check({}, {}, dict(SHARED_NAMES), own, samples=3)
    assert record is not None and record["holds"] and record["attempts"] == []
