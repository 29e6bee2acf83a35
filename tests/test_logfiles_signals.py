"""ULog reader against pyulog; signal choice and windows on real and SITL logs of three kinds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from hexagcs.logfiles import LogError, Topic, load, read_params, signals, windows
from hexagcs.logfiles.flightlog import FlightLog, Provenance

DATA = Path(__file__).parent / "data"
AC_REAL = DATA / "arducopter_4.3.7_quad_auto.bin"
AC_SYSID = DATA / "arducopter_sitl_systemid.bin"
PX4_NEW = DATA / "px4_sitl_events.ulg"
PX4_OLD = DATA / "px4_cubeorange_vtol.ulg"
PX4_ANGLE = DATA / "px4_sitl_angle_step.ulg"


@pytest.fixture(scope="module")
def logs() -> dict[str, FlightLog]:
    return {p.stem: load(p) for p in (AC_REAL, AC_SYSID, PX4_NEW, PX4_OLD)}


@pytest.mark.parametrize("path", [PX4_NEW, PX4_OLD])
def test_ulog_topics_and_parameters_are_pyulogs(path, logs):
    log = logs[path.stem]
    u = ULog(str(path))
    assert len(log.topics) == len(u.data_list)
    for d in u.data_list:
        key = d.name if d.multi_id == 0 else f"{d.name}.{d.multi_id}"
        topic = log.topics[key]
        assert set(topic.fields) == set(d.data)
        for name, values in d.data.items():
            np.testing.assert_array_equal(topic[name], values, err_msg=f"{key}.{name}")
        np.testing.assert_array_equal(topic.t, d.data["timestamp"] * 1e-6)
    assert log.params == {k: float(v) for k, v in u.initial_parameters.items()}
    assert log.params["MC_ROLLRATE_P"] == pytest.approx(0.15)
    assert read_params(path).params == log.params


def test_ulog_provenance_units_and_flight_state(logs):
    new, old = logs[PX4_NEW.stem], logs[PX4_OLD.stem]
    assert (new.provenance.autopilot, new.provenance.version, new.provenance.board) == (
        "PX4", "v1.15.0-dev", "PX4_SITL")  # fmt: skip
    assert "MAV_TYPE 2 (QUADROTOR)" in new.provenance.frame
    assert old.provenance.board == "CUBEPILOT_CUBEORANGE" and "MAV_TYPE 22" in old.provenance.frame
    assert new.topics["vehicle_angular_velocity"].unit("xyz[0]") == "rad/s"
    assert old.topics["sensor_combined"].unit("gyro_rad[2]") == "rad/s"
    assert old.topics["sensor_combined"].unit("accelerometer_m_s2[0]") == "m/s/s"
    assert [m.name for m in new.modes] == ["AUTO_LOITER", "AUTO_TAKEOFF", "AUTO_LOITER",
                                            "AUTO_RTL", "AUTO_LOITER"]  # fmt: skip
    (a0, a1), (f0, f1) = new.armed[0], new.airborne[0]
    assert len(new.armed) == len(new.airborne) == 1 and a0 <= f0 < f1 <= a1
    assert f1 - f0 == pytest.approx(11.39, abs=0.01)


def test_ulog_attitude_and_its_set_point_as_euler_angles():
    # PX4 logs the attitude as a quaternion only: the reader adds its Euler angles, which
    # follow the 5° roll step of the angle verification this log holds.
    from hexagcs.logfiles.ulog import _with_euler

    log = load(PX4_ANGLE)
    att, sp = log.topics["vehicle_attitude"], log.topics["vehicle_attitude_setpoint"]
    assert att.unit("roll") == "rad" and att.unit("q[0]") == ""
    roll = np.interp(sp.t, att.t, att["roll"])
    stepped = sp["roll_body"] > math.radians(4.0)
    assert np.count_nonzero(stepped) > 100
    assert np.median(np.degrees(roll[stepped][-200:])) == pytest.approx(5.0, abs=0.5)
    assert np.max(np.abs(att["pitch"])) < math.radians(4.0)  # the step was on roll
    # The conversion is PX4's own: from q_d it gives the Euler set-point PX4 v1.15 logs
    # beside it (a log without those fields, as later versions write, gets them so).
    fields = {k: v for k, v in sp.fields.items() if not k.endswith("_body")}
    derived = _with_euler("vehicle_attitude_setpoint", fields)
    for name in ("roll_body", "pitch_body", "yaw_body"):
        np.testing.assert_allclose(derived[name], sp[name], atol=1e-5, err_msg=name)
    # where they are logged, they are kept as logged
    assert _with_euler("vehicle_attitude_setpoint", dict(sp.fields))["roll_body"] is sp["roll_body"]


def test_arducopter_signals_in_si_units(logs):
    log = logs[AC_REAL.stem]
    for axis, (u, y) in {
        "roll": ("ROut", "R"),
        "pitch": ("POut", "P"),
        "yaw": ("YOut", "Y"),
    }.items():
        c = signals.choose(log, axis)
        assert (c.input.label, c.output.label, c.closed_loop) == (f"RATE.{u}", f"RATE.{y}", False)
    c = signals.choose(log, "roll")
    t, y, unit = signals.si_values(log, c.output)
    assert unit == "rad/s"
    np.testing.assert_allclose(y, log.topics["RATE"]["R"].astype(float) * math.pi / 180)
    t, v, unit = signals.si_values(log, signals.Signal("CTUN", ("CRt",)))
    assert unit == "m/s"
    np.testing.assert_allclose(v, log.topics["CTUN"]["CRt"].astype(float) * 0.01)


def test_arducopter_windows_of_an_auto_flight_are_airborne_stretches(logs):
    log = logs[AC_REAL.stem]
    c = signals.choose(log, "roll")
    p, segs = windows.plan(log, c)
    (f0, f1), = log.airborne  # fmt: skip
    assert len(segs) == 4 and all(s.kind == "airborne" for s in segs)
    assert all(f0 <= s.t0 < s.t1 <= f1 for s in segs)
    assert [s.power for s in segs] == sorted((s.power for s in segs), reverse=True)
    assert p.est == segs[0] and p.val == segs[1]
    a = signals.align(log, c, p.est.t0, p.est.t1)
    assert a.fs == pytest.approx(10.0, rel=1e-3) and np.allclose(np.diff(a.t), 1 / a.fs)
    with pytest.raises(LogError, match="not while the vehicle was armed and airborne"):
        windows.plan(log, c, (f1 + 1, f1 + 10))
    p, _ = windows.plan(log, c, (f0 - 5, f0 + 20))
    assert (p.est.t0, p.est.t1, p.val) == (f0, f0 + 20, None) and "cut to" in p.notes[0]


def test_systemid_sweeps_give_estimation_and_validation_segments(logs):
    log = logs[AC_SYSID.stem]
    c = signals.choose(log, "roll")
    p, segs = windows.plan(log, c)
    assert [(s.kind, s.axis) for s in segs] == [("SYSTEMID", "roll")] * 2
    assert p.est.t0 != p.val.t0 and all(s.duration == pytest.approx(12.0, abs=0.1) for s in segs)
    sidd = log.topics["SIDD"]
    for s in segs:
        inside = (sidd.t >= s.t0) & (sidd.t <= s.t1)
        assert np.all(sidd["Targ"][inside][[0, -1]] != 0)  # the sweep itself, fades included
    a = signals.align(log, c, p.est.t0, p.est.t1)
    assert a.fs == pytest.approx(100.0, rel=2e-3) and a.y_unit == "rad/s" and a.u_unit == ""
    # pitch was not swept in the recorded part: hover stretches outside the roll sweeps
    pp, psegs = windows.plan(log, signals.choose(log, "pitch"))
    assert all(s.kind == "airborne" for s in psegs)
    assert all(s.t1 <= segs[0].t0 or s.t0 >= segs[0].t1 for s in psegs)
    assert any("excite roll, not pitch" in n for n in pp.notes)


def test_pid_messages_carry_the_rate_in_rad_per_s(logs):
    log = logs[AC_SYSID.stem]
    c = signals.choose(log, "roll", input="PIDR.P+I+D+FF", output="PIDR.Act")
    assert c.input.fields == ("P", "I", "D", "FF") and c.why == "chosen with --input/--output"
    t_pid, act, unit = signals.si_values(log, c.output)
    t_rate, rate, _ = signals.si_values(log, signals.Signal("RATE", ("R",)))
    assert unit == "rad/s"
    np.testing.assert_allclose(np.interp(t_pid, t_rate, rate), act, atol=0.02)
    # the controller output: the PID terms add up to RATE.ROut
    _, out, _ = signals.si_values(log, c.input)
    _, rout, _ = signals.si_values(log, signals.Signal("RATE", ("ROut",)))
    assert np.corrcoef(out, np.interp(t_pid, t_rate, rout))[0, 1] > 0.95


def test_px4_new_topic_names(logs):
    log = logs[PX4_NEW.stem]
    c = signals.choose(log, "pitch")
    assert (c.input.label, c.output.label) == ("vehicle_torque_setpoint.xyz[1]",
                                                "vehicle_angular_velocity.xyz[1]")  # fmt: skip
    p, segs = windows.plan(log, c)
    (f0, f1), = log.airborne  # fmt: skip
    assert len(segs) == 1 and p.val is None and f0 <= p.est.t0 < p.est.t1 <= f1
    a = signals.align(log, c, p.est.t0, p.est.t1)
    assert a.fs == pytest.approx(50.0, rel=0.01) and a.t.size > 500
    closed = load(PX4_NEW, ["vehicle_rates_setpoint", "vehicle_angular_velocity"])
    c = signals.choose(closed, "roll")
    assert c.input.label == "vehicle_rates_setpoint.roll" and c.closed_loop


def test_px4_old_topic_names(logs):
    log = logs[PX4_OLD.stem]
    c = signals.choose(log, "yaw")
    assert (c.input.label, c.output.label) == ("actuator_controls_0.control[2]",
                                                "vehicle_angular_velocity.xyz[2]")  # fmt: skip
    gyro_only = load(PX4_OLD, ["actuator_controls_0", "sensor_combined"])
    c = signals.choose(gyro_only, "roll")
    assert c.output.label == "sensor_combined.gyro_rad[0]"
    a = signals.align(gyro_only, c, 21.0, 25.0)
    rates = (a.input_hz, a.output_hz)
    assert a.fs == min(rates) and max(rates) > 1.2 * min(rates)  # two rates onto the slower
    with pytest.raises(LogError, match="airborne for 1.1 s in all") as err:
        windows.plan(log, c)
    assert "\n" not in str(err.value)


def test_overrides_name_fields_the_log_has(logs):
    log = logs[AC_REAL.stem]
    with pytest.raises(LogError, match="no field RATE.Nope"):
        signals.choose(log, "roll", input="RATE.Nope")
    with pytest.raises(LogError, match="TOPIC.FIELD"):
        signals.choose(log, "roll", output="RATE")
    with pytest.raises(LogError, match="unknown axis"):
        signals.choose(log, "thrust")
    with pytest.raises(LogError, match="T0:T1"):
        windows.parse_window("12-30")


def test_px4_autotune_states_are_segments():
    t = np.arange(0.0, 30.0, 0.01)
    state = np.where(t < 5, 0, np.where(t < 12, 3, np.where(t < 14, 4, np.where(t < 21, 6, 11))))
    sp = np.zeros((t.size, 3))
    sp[state == 3, 0] = np.sin(20 * t[state == 3])
    sp[state == 6, 1] = np.sin(20 * t[state == 6])
    fields = {"timestamp": (t * 1e6).astype(np.uint64), "state": state.astype(np.uint8)}
    fields.update({f"rate_sp[{i}]": sp[:, i] for i in range(3)})
    status = Topic("autotune_attitude_control_status", t, fields)
    log = FlightLog(Path("x.ulg"), "ulog", Provenance("PX4"),
                    topics={status.name: status}, t_end=30.0)  # fmt: skip
    segs = windows.excitation_segments(log)
    assert [(s.axis, round(s.t0), round(s.t1)) for s in segs] == [
        ("roll", 5, 12),
        ("pitch", 14, 21),
    ]


def test_a_broken_ulog_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"ULog\x01\x12\x35" + b"garbage")
    with pytest.raises(LogError, match="cannot read the ULog") as err:
        load(bad)
    assert "\n" not in str(err.value)
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(PX4_NEW.read_bytes()[:150_000])  # what pyulog reads of a cut file is kept
    log = load(cut)
    assert 0 < len(log.topics["vehicle_angular_velocity"]) < 1558


@pytest.mark.parametrize("path", [PX4_NEW, PX4_OLD])
def test_a_parameter_defined_as_text_is_skipped_with_a_note(tmp_path, path, capsys):
    """``int32_t BAT1_N_CELLS`` redefined as ``char[4]`` (was a ValueError traceback): the
    rest of the log is read, the parameter is left out and a note says so."""
    typed = tmp_path / "typed.ulg"
    raw = path.read_bytes()
    assert b"int32_t BAT1_N_CELLS" in raw
    typed.write_bytes(raw.replace(b"int32_t BAT1_N_CELLS", b"char[4] BAT1_N_CELLS"))
    log = load(typed)
    whole = load(path)
    assert "BAT1_N_CELLS" not in log.params and "BAT1_N_CELLS" in whole.params
    assert {k: v for k, v in whole.params.items() if k != "BAT1_N_CELLS"} == log.params
    assert any("BAT1_N_CELLS" in n and "skipped" in n for n in log.notes), log.notes
    assert len(log.topics["vehicle_angular_velocity"]) == len(
        whole.topics["vehicle_angular_velocity"]
    )
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("path", [PX4_NEW, PX4_OLD])
def test_a_ulog_with_1000_bytes_flipped_is_read_with_a_note_or_one_line(tmp_path, path, capsys):
    """1000 random bytes overwritten (seeded; was a ValueError traceback in some): either what
    pyulog can read, with a note that the file is damaged, or one LogError line (exit 5);
    pyulog's own warnings are in the note, not printed among the command's output."""
    raw = np.frombuffer(path.read_bytes(), np.uint8)
    read = refused = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        bad = raw.copy()
        bad[rng.choice(raw.size, 1000, replace=False)] = rng.integers(0, 256, 1000)
        f = tmp_path / f"flipped{seed}.ulg"
        f.write_bytes(bad.tobytes())
        try:
            log = load(f)
        except LogError as exc:
            assert "\n" not in str(exc) and exc.exit_code == 5
            refused += 1
            continue
        assert any("corrupt" in n or "damaged" in n for n in log.notes), log.notes
        read += 1
    assert read + refused == 8 and read  # most damaged files still give their data
    assert capsys.readouterr().out == ""
