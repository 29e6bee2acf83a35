"""Autotune's robust gate: a design that fails on the drawn vehicles is dropped, and says so.

The roll model below is what ``hexagcs autotune missions/smoke.toml`` identified for the
simulated hexarotor (ARX(2,2,1), continuous form). Scaled down in gain, it is a model that
believes the vehicle 2.5 times less responsive than it is, as an identification biased by
feedback can: the fastest design on it that passes every check on the model puts gains
2.5 times too high on the real vehicle.
"""

from __future__ import annotations

from hexagcs.robust.gate import robust_gate
from hexagcs.tune.autotune import OnboardLoop, tune_axis

SMOKE_ROLL = {
    "num": [0.00489092028237792, 1.5382857463709434],
    "den": [1.0, 4.5003151609091105, -1.0022157803470815],
    "delay": 0.01666649999666651,
}
LOOP = OnboardLoop()


def _scaled(k: float) -> dict:
    return {**SMOKE_ROLL, "num": [k * c for c in SMOKE_ROLL["num"]]}


def test_gate_drops_a_design_that_fails_on_drawn_vehicles():
    wrong = _scaled(0.25)
    first = tune_axis("roll", wrong, LOOP)
    assert first.params, first.warnings  # every check on the model passed
    tunes = {"roll": first}
    pool = [tune_axis("roll", wrong, LOOP, 3.0, w) for w in (abs(first.lam) * 0.99, 2.5, 1.2)]
    calls = []

    def candidates(axis):
        calls.append(axis)
        return [[tu for tu in pool if tu.params]]

    record = robust_gate(tunes, {}, candidates, samples=30, seed=5, jobs=1, screen_samples=12)
    a0 = record.attempts[0]
    assert not a0["holds"] and "roll" in a0["dropped"]
    assert "overshoot" in a0["dropped"]["roll"]  # the summary says why
    assert calls == ["roll"]  # screened once
    screen = record.screens["roll"]
    assert len(screen) >= 2 and screen == sorted(screen, key=lambda r: -r["pass_share"])
    final = tunes["roll"]
    assert any("dropped before upload: robust check" in w for w in final.warnings)
    if final.params:
        assert record.holds and record.attempts[-1]["holds"]
        assert final.lam != first.lam
    else:
        assert "roll" in record.dropped_axes


def test_gate_keeps_a_design_that_holds():
    right = tune_axis("roll", SMOKE_ROLL, LOOP)
    tunes = {"roll": right}
    record = robust_gate(tunes, {}, lambda ax: [], samples=30, seed=5, jobs=1)
    assert not record.screens
    assert record.holds and len(record.attempts) == 1
    assert tunes["roll"] is right


def test_gate_drops_the_thesis_pitch_design_that_ran_away():
    # The pitch model of a `hexagcs autotune missions/thesis_sim.toml` run (mission seed 4):
    # its design at λ = −1.4 ± 1.43j passes every check on the model, and on drawn
    # vehicles the cascade above it rocks until it diverges, past the 60° abort bound
    # (17 of 200 draws; 3 of the first 40).
    from pathlib import Path

    from hexagcs.ident.modelfile import load_model
    from hexagcs.tune.pipeline import checked_fallback, fallback_designs, tune_from_models

    model = load_model(Path(__file__).parent / "data" / "thesis_pitch_runaway.json")
    first, _ = tune_from_models("pitch", [model], model, LOOP)
    assert first.params and first.margins["flown_pm_deg"] >= 50.0, first.warnings
    assert abs(first.lam - complex(-1.4, 1.4283)) < 1e-3
    tunes = {"pitch": first}
    record = robust_gate(
        tunes,
        {},
        lambda ax: fallback_designs(ax, [model], LOOP, first.m),
        confirm=lambda tu: checked_fallback(tu, LOOP),
        samples=40,
        screen_samples=12,
        jobs=1,
    )
    a0 = record.attempts[0]
    assert not a0["holds"] and "pitch" in a0["dropped"]
    assert a0["failed"].get("unstable", 0) > 0 and a0["failed"].get("peak angle", 0) > 0
    assert "unstable" in a0["dropped"]["pitch"]  # the summary says why
    final = tunes["pitch"]
    assert final.lam != first.lam
    assert any("dropped before upload" in w for w in final.warnings)
    if final.params:
        assert record.attempts[-1]["holds"]
    else:
        assert "pitch" in record.dropped_axes


def test_the_gate_flies_the_angle_p_designed_on_a_slow_rate_loop():
    # The same pitch design, flown as autotune uploads it: with the angle P the angle stage
    # designs on its closed rate loop (1.7/s) instead of the vehicle's 4/s, which is faster
    # than the 1.4 rad/s rate loop under it. The draws that ran away hold.
    from pathlib import Path

    from hexagcs.autopilots.hexa_sitl.profile import HexaSitl
    from hexagcs.ident.modelfile import load_model
    from hexagcs.tune.angle_stage import design_axis
    from hexagcs.tune.pipeline import tune_from_models
    from sitl.headless import merged_params

    model = load_model(Path(__file__).parent / "data" / "thesis_pitch_runaway.json")
    first, _ = tune_from_models("pitch", [model], model, LOOP)
    params = merged_params({})
    profile = HexaSitl()
    designed = []

    def outer(tu):
        a = design_axis(tu, profile, {**params, **tu.params})
        designed.append(a.params)
        return a.params

    tunes = {"pitch": first}
    record = robust_gate(
        tunes, {}, lambda ax: [], samples=40, screen_samples=12, jobs=1, outer=outer
    )
    (p,) = (d["ATC_ANG_PIT_P"] for d in designed)  # designed once for the design
    assert 0.5 < p < 0.5 * params["ATC_ANG_PIT_P"]
    a0 = record.attempts[0]
    assert a0["axes"]["pitch"]["params"]["ATC_ANG_PIT_P"] == p  # flown with it, and said
    assert a0["holds"] and a0["failed"] == {} and record.holds
    assert tunes["pitch"] is first


def test_a_confirmed_fallback_is_flown_with_the_angle_p_designed_with_its_weights():
    # The gate screens a fallback design with the set-point weights it was designed with
    # and confirms it with those chosen for it: the same poles around another closed rate
    # loop. The full check flies the confirmed rate gains with the angle P designed on
    # them, as the angle stage designs it for upload, not the one of the screened loop.
    from pathlib import Path

    from hexagcs.autopilots.hexa_sitl.profile import HexaSitl
    from hexagcs.ident.modelfile import load_model
    from hexagcs.robust.gate import OuterLoops
    from hexagcs.tune.angle_stage import design_axis
    from hexagcs.tune.pipeline import checked_fallback, fallback_designs
    from hexagcs.tune.setpoint import setpoint_target
    from sitl.headless import merged_params

    model = load_model(Path(__file__).parent / "data" / "thesis_pitch_runaway.json")
    profile, params = HexaSitl(), merged_params({})
    target = setpoint_target(profile)

    def angle_p(tu):
        return design_axis(tu, profile, {**params, **tu.params}).params

    screened = confirmed = None
    for cand in next(iter(fallback_designs("pitch", [model], LOOP))):
        checked, _ = checked_fallback(cand, LOOP, setpoint=target)
        if checked is not None and checked.params["ATC_RAT_PIT_SPP"] < 1.0:
            screened, confirmed = cand, checked
            break
    assert confirmed is not None and screened.params["ATC_RAT_PIT_SPP"] == 1.0
    assert (confirmed.lam, confirmed.model) == (screened.lam, screened.model)
    loops = OuterLoops(angle_p)
    on_screened = loops.gains("pitch", screened)
    on_confirmed = loops.gains("pitch", confirmed)
    assert on_screened["ATC_ANG_PIT_P"] == angle_p(screened)["ATC_ANG_PIT_P"]
    assert on_confirmed["ATC_ANG_PIT_P"] == angle_p(confirmed)["ATC_ANG_PIT_P"]
    assert on_confirmed["ATC_ANG_PIT_P"] < on_screened["ATC_ANG_PIT_P"]
    assert on_confirmed["ATC_RAT_PIT_SPP"] == confirmed.params["ATC_RAT_PIT_SPP"]
