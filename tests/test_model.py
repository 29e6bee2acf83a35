"""Physics: the fast kernel against the readable reference, trim, frames, signs, ground."""

import numpy as np
import pytest

from sitl.core import SimCore
from sitl.fast import kernel
from sitl.fast import layout as L
from sitl.model import airframe, rigid_body, thruster
from sitl.model.plant import Plant, hover_trim
from sitl.params import defaults


@pytest.fixture(scope="module")
def params():
    p = defaults()
    p["SIM_SENS_NOISE"] = 0
    return p


def _random_state(rng, n):
    x = np.zeros(12 + n)
    x[0:3] = rng.normal(0, 5, 3)
    x[3:6] = rng.normal(0, 3, 3)
    x[6:9] = rng.uniform(-0.6, 0.6, 3)
    x[9:12] = rng.normal(0, 1.5, 3)
    x[12:] = rng.uniform(250, 500, n)
    return x


@pytest.mark.parametrize("frame", [1, 2, 3])
def test_fast_derivative_matches_reference(params, frame):
    p = dict(params, FRAME_CLASS=frame, **airframe.FRAME_PRESETS[frame])
    core = SimCore(p)
    plant = core.plant
    rng = np.random.default_rng(frame)
    out = np.zeros(12 + plant.n_rotors)
    for _ in range(20):
        x = _random_state(rng, plant.n_rotors)
        volts = rng.uniform(5, 12, plant.n_rotors)
        wind = rng.normal(0, 3, 3)
        ref = rigid_body.derivative(plant, x, volts, wind)
        f_fast = np.zeros(3)
        kernel.derivative(x, volts, wind[0], wind[1], wind[2], core.pp, core.geom, out, f_fast)
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(f_fast, rigid_body.specific_force(plant, x, wind), atol=1e-12)


def test_fast_rk4_trajectory_matches_reference(params):
    core = SimCore(params)
    plant = core.plant
    rng = np.random.default_rng(7)
    x_ref = _random_state(rng, plant.n_rotors)
    x_ref[2] = -50.0
    x_fast = x_ref.copy()
    volts = np.full(plant.n_rotors, 9.9) + rng.normal(0, 0.2, plant.n_rotors)
    wind = np.array([1.0, -2.0, 0.0])
    work = np.zeros((7, x_fast.size))
    dt = core.dt
    for _ in range(500):
        x_ref = rigid_body.rk4_step(plant, x_ref, volts, wind, dt)
        kernel.rk4(
            x_fast,
            volts,
            *wind,
            core.pp,
            core.geom,
            dt,
            *work[:4],
            work[5],
            np.zeros(3),
            np.zeros(3),
        )
    np.testing.assert_allclose(x_fast, x_ref, rtol=1e-9, atol=1e-9)


def test_hover_trim_within_throttle_band(params):
    trim = hover_trim(Plant.from_params(params))
    assert 40.0 <= trim.throttle_pct <= 70.0
    # Thrust equals weight at the trim speed, and the motor is at rest there.
    plant = Plant.from_params(params)
    assert plant.n_rotors * plant.k_t * trim.omega**2 == pytest.approx(plant.mass * plant.gravity)
    v = thruster.esc_voltage(trim.pwm, plant.batt_v)
    acc = thruster.motor_acceleration(
        v, trim.omega, plant.kv, plant.kt, plant.res, plant.ip, plant.k_q
    )
    assert abs(acc) < 1e-6


def test_table31_esc_map_alone_cannot_hover(params):
    p = dict(params, SIM_BATT_V=float(thruster.esc_curve(thruster.PWM_MAX)))
    with pytest.raises(ValueError, match="cannot hover"):
        hover_trim(Plant.from_params(p))


def test_hexa_mixer_is_thesis_4_16():
    geom = airframe.make_geometry(6, 0.32)
    s = np.sqrt(3) / 2
    expected = np.array(
        [
            [-0.5, s, -1, 1],
            [-1, 0, 1, 1],
            [-0.5, -s, -1, 1],
            [0.5, -s, 1, 1],
            [1, 0, -1, 1],
            [0.5, s, 1, 1],
        ]
    )
    np.testing.assert_allclose(airframe.mixer_matrix(geom), expected, atol=1e-12)


@pytest.mark.parametrize("n", [4, 6, 8])
def test_mixer_columns_give_pure_virtual_torques(n):
    """Each mixer column, as small thrust changes, produces only its own torque."""
    geom = airframe.make_geometry(n, 0.3)
    mix = airframe.mixer_matrix(geom)
    kq_over_kt = 0.01
    for col, want in enumerate(("roll", "pitch", "yaw", "thrust")):
        dthrust = mix[:, col]  # thrust change per rotor ∝ rotor signal near hover
        torque = np.array(
            [
                np.sum(-geom.y * dthrust),
                np.sum(geom.x * dthrust),
                np.sum(-geom.spin * kq_over_kt * dthrust),
            ]
        )
        force = np.sum(dthrust)
        axis = {"roll": 0, "pitch": 1, "yaw": 2}.get(want)
        for k in range(3):
            if k == axis:
                assert torque[k] > 1e-6
            else:
                assert abs(torque[k]) < 1e-12
        if want == "thrust":
            assert force > 0
        else:
            assert abs(force) < 1e-12


def test_geometry_conventions_hexa():
    g = airframe.make_geometry(6, 0.32)
    # Rotor 1 front right at 30°, numbering clockwise, spin alternating from clockwise.
    assert g.x[0] > 0 and g.y[0] > 0
    assert g.x[1] == pytest.approx(0, abs=1e-12) and g.y[1] > 0
    np.testing.assert_array_equal(g.spin, [1, -1, 1, -1, 1, -1])


def test_warm_up_leaves_the_vehicle_where_it_was(params):
    # The SITL compiles its kernel before it listens; that must not move the vehicle or
    # shift its noise: a warmed core flies the same records as a cold one.
    warm, cold = SimCore(params, seed=5), SimCore(params, seed=5)
    warm.warm_up()
    inputs = np.zeros((200, L.IN_SIZE))
    inputs[:, L.IN_THR] = 0.6
    inputs[:, L.IN_ARMED] = 1.0
    np.testing.assert_array_equal(warm.run(inputs), cold.run(inputs))
    assert warm.tick == cold.tick == 200
