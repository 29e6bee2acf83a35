"""Flight software in closed loop: PID (4.5), hover, signs, steps, limits, ground, seeds."""

import math

import numpy as np
import pytest

from sitl.flight.modes import ALT_HOLD, STABILIZE
from sitl.flight.pid import pid_update
from sitl.flight.throttle import throttle_c1, throttle_for, throttle_map
from sitl.headless import Scenario, hover_stick, merged_params, run_scenario
from sitl.model.airframe import FRAME_PRESETS

QUIET = {"SIM_SENS_NOISE": 0}


def test_discrete_pd_matches_4_5_by_hand():
    kp, kd, mu, ts = 10.0, 20.0, 0.001, 1 / 60
    ref = [0.0, 1.0, 1.0, 1.0, 0.5, 0.5]
    meas = [0.0, 0.0, 0.2, 0.5, 0.6, 0.55]
    mem = np.zeros(3)
    mem[2] = 0.0
    d_prev, e_prev = 0.0, 0.0
    for r, y in zip(ref, meas, strict=True):
        e = r - y
        # (4.5): d[k] = KDµ/(KDµ+Ts) d[k−1] + (e[k] − e[k−1])/(KDµ+Ts)
        d = kd * mu / (kd * mu + ts) * d_prev + (e - e_prev) / (kd * mu + ts)
        expected = kp * e + kd * d
        got = pid_update(mem, 0, r, y, kp, 0.0, kd, mu, 1.0, 1.0, 0.0, 1e9, ts, 0.0)
        assert got == pytest.approx(expected, rel=1e-12)
        d_prev, e_prev = d, e


def test_pid_limits_and_antiwindup():
    mem = np.zeros(3)
    for _ in range(200):
        u = pid_update(mem, 0, 10.0, 0.0, 1.0, 5.0, 0.0, 0.0, 1.0, 1.0, 20.0, 50.0, 0.01, 0.0)
    assert 5.0 * mem[0] == pytest.approx(20.0)  # integral clamped at IMAX
    assert u == pytest.approx(30.0)
    mem = np.zeros(3)
    for _ in range(200):
        u = pid_update(mem, 0, 10.0, 0.0, 10.0, 5.0, 0.0, 0.0, 1.0, 1.0, 20.0, 50.0, 0.01, 0.0)
        assert u <= 50.0
    # Output saturated by the P term: the integral was not allowed to wind up.
    assert mem[0] == pytest.approx(0.0)


def test_throttle_map_end_points_and_inverse():
    for c2 in (0.0, 0.5, 2.0):
        assert throttle_map(0.0, c2, 100.0) == pytest.approx(-100.0)
        assert throttle_map(1.0, c2, 100.0) == pytest.approx(100.0)
        for rc in (0.2, 0.5, 0.8):
            assert throttle_for(throttle_map(rc, c2, 100.0), c2, 100.0) == pytest.approx(rc)
    # c1 from the end-point condition replaces the garbled (4.12).
    assert throttle_c1(1.0, 100.0) == pytest.approx(200.0 / (math.e - 1.0))


def _steady(r, name, t0):
    return r[name][r.t >= t0]


def test_alt_hold_hovers_hands_off():
    r = run_scenario(Scenario(duration=20, start_altitude=5, params=QUIET))
    alt = -_steady(r, "z", 2.0)
    assert np.all(np.abs(alt - 5.0) < 0.3)
    assert np.max(np.abs(np.degrees(r["true_roll"]))) < 0.5
    assert np.max(np.hypot(r["x"], r["y"])) < 0.5


def test_stabilize_hovers_at_trim_stick():
    p = merged_params(QUIET)
    stick = hover_stick(p)
    assert 0.4 <= stick <= 0.7  # the (4.11) stick position of the trim
    r = run_scenario(Scenario(duration=10, start_altitude=5, mode=STABILIZE, params=QUIET))
    assert np.all(np.abs(r["vd"][r.t > 1]) < 0.2)


def _stick_step(axis, value, t0, t1, thr=0.5):
    def f(t):
        s = np.zeros((len(t), 4))
        s[:, 3] = thr
        s[(t >= t0) & (t < t1), axis] = value
        return s

    return f


def test_sign_conventions():
    # Positive roll stick: right side down (φ > 0) with p > 0.
    r = run_scenario(
        Scenario(duration=2, start_altitude=5, params=QUIET, sticks=_stick_step(0, 0.5, 0.5, 2))
    )
    assert r["true_roll"][-1] > math.radians(3) and np.max(r["true_p"]) > 0.1
    # Positive pitch stick: nose up.
    r = run_scenario(
        Scenario(duration=2, start_altitude=5, params=QUIET, sticks=_stick_step(1, 0.5, 0.5, 2))
    )
    assert r["true_pitch"][-1] > math.radians(3) and np.max(r["true_q"]) > 0.1
    # Positive yaw stick: clockwise seen from above (ψ and r increase).
    r = run_scenario(
        Scenario(duration=3, start_altitude=5, params=QUIET, sticks=_stick_step(2, 0.5, 0.5, 3))
    )
    assert r["true_yaw"][-1] > math.radians(5) and r["true_r"][-1] > 0.1


def test_pure_roll_couples_little_into_pitch_and_yaw():
    r = run_scenario(
        Scenario(duration=4, start_altitude=5, params=QUIET, sticks=_stick_step(0, 0.6, 0.5, 2.5))
    )
    assert np.max(np.abs(r["true_roll"])) > math.radians(10)
    assert np.max(np.abs(r["true_pitch"])) < math.radians(0.5)
    assert np.max(np.abs(r["true_yaw"])) < math.radians(0.5)


def test_table41_follows_20deg_roll_step_within_limits():
    p = merged_params(QUIET)
    r = run_scenario(
        Scenario(
            duration=8,
            start_altitude=10,
            params=QUIET,
            sticks=_stick_step(0, 20 / p["ANGLE_MAX"], 1, 6),
        )
    )
    roll = np.degrees(r["true_roll"])
    during = (r.t > 4) & (r.t < 6)
    assert np.min(roll[during]) > 15.0  # followed the step …
    assert np.max(np.abs(roll)) < 30.0  # … without flipping or overshooting far
    assert np.max(np.abs(np.degrees(r["roll_cmd"]))) <= p["ANGLE_MAX"] + 1e-9
    assert np.max(np.abs(np.degrees(r["p_des"]))) <= p["ATC_RATE_MAX"] + 1e-9
    assert np.max(np.abs(r["up"])) <= p["ATC_OUT_MAX"] + 1e-9
    assert np.all((r.pwm >= 1000) & (r.pwm <= 2000))
    assert abs(roll[-1]) < 10.0  # and came back towards level


@pytest.mark.parametrize("frame", [1, 3])
def test_quad_and_octa_hover(frame):
    params = dict(QUIET, FRAME_CLASS=frame, **FRAME_PRESETS[frame])
    r = run_scenario(Scenario(duration=10, start_altitude=5, params=params))
    assert r.n_rotors == {1: 4, 3: 8}[frame]
    assert np.all(np.abs(-_steady(r, "z", 2.0) - 5.0) < 0.3)


def test_ground_rest_takeoff_and_landing_without_tunnel_or_bounce():
    def mode_and_sticks(t):
        s = np.zeros((len(t), 4))
        s[:, 3] = 0.5
        s[(t > 1) & (t < 4), 3] = 0.85  # climb
        s[t > 8, 3] = 0.1  # descend to the ground
        return s

    disarmed = run_scenario(Scenario(duration=3, armed=False, params=QUIET))
    assert np.all(disarmed["z"] == 0.0) and np.all(disarmed["on_ground"] == 1.0)

    r = run_scenario(Scenario(duration=25, params=QUIET, sticks=mode_and_sticks, mode=ALT_HOLD))
    z = r["z"]
    assert np.all(z <= 0.0)  # never below the ground
    assert np.min(z) < -2.0  # it did take off
    touchdown = np.argmax((r.t > 8) & (r["on_ground"] > 0.5))
    assert touchdown > 0
    assert np.all(r["on_ground"][touchdown:] == 1.0)  # no bounce after touchdown
    assert np.all(z[touchdown:] == 0.0)


def test_same_seed_same_series_and_noise_off_repeatable():
    sc = dict(duration=5, start_altitude=5, sticks=_stick_step(0, 0.3, 1, 3))
    a = run_scenario(Scenario(seed=3, **sc))
    b = run_scenario(Scenario(seed=3, **sc))
    c = run_scenario(Scenario(seed=4, **sc))
    np.testing.assert_array_equal(a.rec, b.rec)
    assert not np.array_equal(a.rec, c.rec)
    q1 = run_scenario(Scenario(seed=1, params=QUIET, **sc))
    q2 = run_scenario(Scenario(seed=2, params=QUIET, **sc))
    np.testing.assert_array_equal(q1.rec, q2.rec)


def test_loiter_holds_position_and_sticks_move_it():
    from sitl.flight.modes import LOITER

    def sticks(t):
        s = np.zeros((len(t), 4))
        s[:, 3] = 0.5
        s[(t > 10) & (t < 12), 1] = -1.0  # pitch stick forward: fly north
        return s

    p = dict(QUIET, SIM_WIND_SPD=3.0, SIM_WIND_DIR=90.0)
    r = run_scenario(Scenario(duration=25, start_altitude=5, mode=LOITER, params=p, sticks=sticks))
    still = (r.t > 5) & (r.t < 10)
    assert np.max(np.hypot(r["x"][still], r["y"][still])) < 1.0  # holds against the wind
    assert r["x"][-1] > 5.0  # moved north and holds there
    assert abs(r["vn"][-1]) < 0.3


def test_onboard_position_hold_during_excitation_keeps_drift_small():
    def exc(t):
        v = np.radians(15) * np.sin(2 * np.pi * 0.2 * t)
        return v, np.full(len(t), 1)

    free = run_scenario(Scenario(duration=60, start_altitude=10, excitation=exc, params=QUIET))
    held = run_scenario(
        Scenario(duration=60, start_altitude=10, excitation=exc, params=QUIET, poshold=0.3)
    )
    d_free = np.max(np.hypot(free["x"], free["y"]))
    d_held = np.max(np.hypot(held["x"], held["y"]))
    assert d_held < 15.0 and d_held < 0.5 * d_free
    # The excited roll still swings about as far as without the hold.
    assert np.ptp(held["true_roll"]) > 0.8 * np.ptp(free["true_roll"])


def test_rate_only_excitation_bypasses_the_angle_loop():
    def exc(t):
        return np.where((t > 1) & (t < 2), np.radians(20), 0.0), np.full(len(t), 7)

    with_angle = run_scenario(
        Scenario(duration=2.5, start_altitude=10, excitation=exc, params=QUIET)
    )
    rate_only = run_scenario(
        Scenario(duration=2.5, start_altitude=10, excitation=exc, params=QUIET, rate_only=True)
    )
    sel = (rate_only.t > 1.6) & (rate_only.t < 2.0)
    # Alone, the rate loop holds the commanded 20°/s (its P–D settles near it) …
    assert np.mean(np.degrees(rate_only["p_des"][sel])) == pytest.approx(20.0)
    assert np.mean(np.degrees(rate_only["true_p"][sel])) > 12.0
    # … while the angle loop, left in, pulls the rate back towards level.
    assert np.mean(with_angle["true_p"][sel]) < 0.7 * np.mean(rate_only["true_p"][sel])
