"""The design against the flight, and warnings that say what to do."""

from __future__ import annotations

from hexagcs.tune.advice import advise, design_vs_flight, doublet_text
from hexagcs.tune.autotune_report import design_lines


def test_design_vs_flight_keeps_the_goals_and_says_which_way_it_differs():
    ok = design_vs_flight(
        {"overshoot_pct": 19.4, "rise_s": 0.1}, {"overshoot_pct": 22.0, "rise_s": 0.11}
    )
    assert ok["as_designed"] and ok["verdict"].startswith("flown as designed")
    bad = design_vs_flight(
        {"overshoot_pct": 19.4, "rise_s": 0.1}, {"overshoot_pct": 32.3, "rise_s": 0.1}
    )
    assert bad["as_designed"] is False and abs(bad["overshoot_gap_pts"] - 12.9) < 1e-9
    assert "12.9 points more than designed" in bad["verdict"] and "--pole" in bad["verdict"]
    slow = design_vs_flight(
        {"overshoot_pct": 10.0, "rise_s": 0.1}, {"overshoot_pct": 10.0, "rise_s": 0.2}
    )
    assert slow["as_designed"] is False and "slower" in slow["verdict"]
    none = design_vs_flight({"overshoot_pct": 10.0, "rise_s": 0.1}, {})
    assert none["as_designed"] is None and none["verdict"].startswith("not verified")


def test_warnings_say_what_to_do():
    w = "designed on arx(3,2,2) with m = 3: the best model (fd(4,2)) with m = 3 had no feasible design"
    text = advise(w)
    assert text.startswith(w) and "fits the data worse than fd(4,2):" in text
    assert "hexagcs tune" in text
    assert advise("something else") == "something else"
    assert "100 % = as designed" in doublet_text(-4.0)


def test_the_report_names_the_models_and_the_verdict_per_axis():
    summary = {
        "ident": {"pitch": {"best_fit": "fd(4,2)"}},
        "axes": {
            "pitch": {
                "model": "fd(4,2)",
                "design_model": "fd(4,2) reduced to 2 poles, 0 zeros, delay",
                "reduction": {
                    "error_vs_identified": {"max_mag_err_db": 0.36, "max_phase_err_deg": 4.8},
                    "error_vs_truth": {"max_mag_err_db": 0.1, "max_phase_err_deg": 5.8},
                },
                "verified": {"doublet_design_fit_pct": 81.0},
                "design_vs_flight": design_vs_flight(
                    {"overshoot_pct": 18.6, "rise_s": 0.22}, {"overshoot_pct": 20.4, "rise_s": 0.14}
                ),
            }
        },
    }
    (line, _) = design_lines(summary)
    assert "identified fd(4,2)" in line and "designed on fd(4,2) reduced to" in line
    assert "0.36 dB / 4.8° from it" in line and "from the truth" in line
    assert "the flight differs from the design" in line


def test_the_flight_is_judged_against_the_design_on_the_target_it_was_given(tmp_path):
    import numpy as np

    from hexagcs.tune.advice import design_response
    from hexagcs.tune.autotune import step_from_dataset

    # a loop designed to overshoot (ζ 0.5 at 30 rad/s), given a target that an
    # acceleration limit ramps up and an angle loop pushes past the stick's step, as
    # ArduCopter's ACRO does, and flying exactly as designed on that target
    w, z = 30.0, 0.5
    cl = {"num": [w * w], "den": [1.0, 2 * z * w, w * w]}
    t = np.arange(0, 1.0, 1 / 400)
    ref = np.clip((t - 0.1) / 0.05, 0.0, 1.0) * 0.35
    ref = ref + 0.1 * np.exp(-(((t - 0.25) / 0.05) ** 2))
    y = design_response(cl, t, ref)
    path = tmp_path / "roll_step_up.npz"
    np.savez(path, t=t, y=y, ref=ref)
    v = step_from_dataset(path, cl)
    assert abs(v["designed_on_target_overshoot_pct"] - v["overshoot_pct"]) < 1e-3
    assert abs(v["designed_on_target_rise_s"] - v["rise_s"]) < 1e-4
    designed = {"overshoot_pct": 16.3, "rise_s": 0.04}  # the design's own step
    dv = design_vs_flight(designed, v)
    assert dv["as_designed"] and dv["design_step"]["overshoot_pct"] == 16.3
    assert dv["judged_against"] == "designed_on_flown_target"
    assert dv["designed_on_flown_target"]["overshoot_pct"] == v["designed_on_target_overshoot_pct"]
    assert dv["designed"] == dv["designed_on_flown_target"]


def test_the_flight_is_judged_against_the_step_predicted_for_the_verification():
    # the design's own step promises 19.4 %; the step predicted for the verification (the
    # rate loop inside what the verification flies) says 31 %, and the flight did 32.3 %
    designed = {"overshoot_pct": 19.4, "rise_s": 0.019}
    flown = {
        "overshoot_pct": 32.3,
        "rise_s": 0.0205,
        "designed_on_target_overshoot_pct": 20.0,
        "designed_on_target_rise_s": 0.019,
    }
    predicted = {"overshoot_pct": 31.0, "rise_s": 0.021}
    dv = design_vs_flight(designed, flown, predicted)
    assert dv["judged_against"] == "predicted" and dv["designed"] == predicted
    assert dv["as_designed"] and abs(dv["overshoot_gap_pts"] - 1.3) < 1e-9
    assert dv["design_step"]["overshoot_pct"] == 19.4
    # without the prediction the same flight is judged against the design on its target
    assert design_vs_flight(designed, flown)["as_designed"] is False
