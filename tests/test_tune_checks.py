"""Reality checks: the loop as flown against the design."""

import math

import pytest

from hexagcs.errors import RefusedError
from hexagcs.tune.checks import OnboardLoop, check, enforce, simulate_onboard
from hexagcs.tune.dominant_poles import design
from hexagcs.tune.plant import Plant

THESIS = Plant((0.0003662, 8.649), (1.0, 4.303, 0.6024))


def test_benign_design_has_no_warnings():
    r = check(design(THESIS, -2 + 4j, 3), OnboardLoop())
    assert r.warnings == ()
    assert r.flown_margins.pm_deg < r.designed_margins.pm_deg  # sampling costs phase
    assert abs(r.flown_step.overshoot_pct - r.designed_step.overshoot_pct) < 10
    enforce(r, strict=True)  # nothing to refuse


def test_large_delay_warns_and_strict_refuses():
    r = check(design(THESIS.with_delay(0.1), -2 + 4j, 3), OnboardLoop())
    text = " | ".join(r.warnings)
    assert "phase margin" in text and "< 30°" in text
    assert "gain margin" in text
    assert r.flown_margins.pm_deg < 30
    enforce(r, strict=False)
    with pytest.raises(RefusedError, match="phase margin") as exc:
        enforce(r, strict=True)
    assert exc.value.exit_code == 4


def test_nearby_zero_warns():
    r = check(
        design(THESIS, -2 + 2j, 3), OnboardLoop()
    )  # zero at −2.76 ± 0.91j, 1.32 from λ (< α = 2)
    assert any("zero at -2.756" in w for w in r.warnings)


def test_fast_loop_without_filter_flies_like_the_design():
    d = design(THESIS, -2 + 4j, 3)
    # A small step keeps the derivative kick KD·r/(Tf + Ts) below the output limit.
    loop = OnboardLoop(rate_hz=2000.0, tf=1e-4, sim_rate_hz=20000.0, step=math.radians(0.1))
    r = check(d, loop)
    assert r.flown_step.overshoot_pct == pytest.approx(r.designed_step.overshoot_pct, abs=1.0)
    assert r.flown_step.rise_s == pytest.approx(r.designed_step.rise_s, rel=0.05)


def test_output_limit_and_saturation_warning():
    d = design(THESIS, -2 + 4j, 3)
    loop = OnboardLoop(out_max=2.0, step=math.radians(200))
    t, y, u = simulate_onboard(d.plant, d.kp, d.ki, d.kd, loop, 3.0)
    assert max(abs(u)) == pytest.approx(2.0)
    r = check(d, loop)
    assert any("limit" in w for w in r.warnings)


def test_delay_is_simulated():
    d = design(THESIS, -2 + 4j, 3)
    loop = OnboardLoop()
    t, y, _ = simulate_onboard(THESIS.with_delay(0.1), d.kp, d.ki, d.kd, loop, 1.0)
    assert max(abs(y[t < 0.099])) == 0.0 and abs(y[t > 0.12]).max() > 0


def test_negative_gain_margin_around_an_unstable_plant_is_a_fact_with_its_meaning():
    # an unstable pole, as blade flapping gives hexa-sitl's roll and pitch (a slow
    # pendulum pair): every stabilising loop then has a lower gain limit
    roll = Plant((1.5,), (1.0, 3.85, -2.175), 0.013)  # (s − 0.5)(s + 4.35)
    from hexagcs.tune.pipeline import tune_axis

    tu = tune_axis("roll", roll, OnboardLoop())
    rep = tu.check
    assert rep is not None and rep.designed_margins.gm_db < 0
    assert not any("gain margin" in w for w in rep.warnings), rep.warnings
    (note,) = [n for n in rep.notes if "designed loop" in n]
    assert "lower gain limit" in note and "unstable pole (0.5 rad/s) makes" in note
    assert "unstable below" in note and "phase margin" in note
    assert tu.notes == list(rep.notes)


def test_small_positive_gain_margin_stays_a_warning_that_says_what_to_do():
    from hexagcs.tune.checks import gain_margin_message
    from hexagcs.tune.margins import Margins

    text, expected = gain_margin_message(Margins(3.0, 40.0, 20.0, 10.0), "designed loop", 6.0,
                                         THESIS, True)  # fmt: skip
    assert not expected and "raising the gains by 3.0 dB makes the loop unstable" in text
    assert "slower dominant pole pair" in text
    assert gain_margin_message(Margins(8.0, 40.0, 20.0, 10.0), "x", 6.0, THESIS, True) == (
        "",
        False,
    )


def test_a_design_without_a_controller_is_flown_by_its_loops_own():
    from hexagcs.autopilots.loops import loop_controller
    from hexagcs.errors import UnsupportedError

    # hexa-sitl's loop: its PID with the loop's settings (Tf, set-point weight, limits)
    loop = OnboardLoop(rate_hz=100.0, out_max=50.0, imax=7.0, tf=0.01, spw=0.5)
    pid = loop_controller(loop, 1.0, 2.0, 0.1)
    assert type(pid).__name__ == "HexaSitlPID"
    assert (pid.kp, pid.ki, pid.kd, pid.tf, pid.spw, pid.imax, pid.out_max, pid.rate_hz) == (
        1.0, 2.0, 0.1, 0.01, 0.5, 7.0, 50.0, 100.0)  # fmt: skip
    # a loop whose controller needs its vehicle's own settings is not flown as hexa-sitl's
    d = design(THESIS, -2 + 4j, 3)
    for key in ("arducopter", "px4"):
        other = OnboardLoop(rate_hz=400.0, out_max=1.0, autopilot=key)
        with pytest.raises(UnsupportedError, match="vehicle's own settings"):
            check(d, other)
