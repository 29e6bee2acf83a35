"""One log path for campaign datasets: the log is opened by :func:`hexagcs.logfiles.load`
whatever its format, and cut through the profile's :class:`LogSignals`."""

import asyncio
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from hexagcs import logfiles
from hexagcs.autopilots import PX4, profile_by_key
from hexagcs.campaigns.datasets import (
    COLUMNS,
    Window,
    cut,
    refine_windows,
    with_delivered_controls,
    write_datasets,
)
from hexagcs.campaigns.mission import load_mission, parse_mission
from hexagcs.campaigns.runner import Options, run_campaign
from hexagcs.errors import FileFormatError
from hexagcs.logfiles.dataflash import read_messages

DATA = Path(__file__).parent / "data"
MISSIONS = Path(__file__).parent.parent / "missions"

# Two manoeuvres at PX4's 50 Hz logging rate, so that the dataset holds the records as
# logged: on the pilot path (PX4 has no onboard excitation hexagcs starts), rate references.
PX4_MISSION = """
[mission]
name = "px4_log"
path = "pilot"
rate_hz = 50
angle_limit_deg = 25
altitude_m = 5

[[manoeuvre]]
name = "roll_chirp"
axis = "roll"
input = "rate"
signal = "chirp"
amplitude = 5
f_start_hz = 0.5
f_stop_hz = 4.0
duration_s = 12
use = "estimation"

[[manoeuvre]]
name = "yaw_doublet"
axis = "yaw"
input = "rate"
signal = "doublet"
amplitude = 5
pulse_s = 1.0
use = "validation"
"""
# In px4_sitl_events.ulg (µs since boot): the take-off (AUTO_TAKEOFF) and the return (AUTO_RTL).
TAKEOFF_US = (1_710_773_366_000_000, 1_710_773_371_000_000)
RETURN_US = (1_710_773_373_000_000, 1_710_773_378_000_000)


def _pyulog(path: Path, topic: str) -> dict:
    return ULog(str(path), [topic]).get_dataset(topic).data


def test_a_px4_ulog_is_cut_into_datasets_through_the_px4_signals(tmp_path):
    log = DATA / "px4_sitl_events.ulg"
    mission = parse_mission(PX4_MISSION, tmp_path / "px4.toml")
    roll, yaw = mission.manoeuvres
    windows = [Window(roll, *TAKEOFF_US), Window(yaw, *RETURN_US)]
    signals = PX4().log_signals()
    summary = write_datasets(log, windows, mission, tmp_path / "ds", 1.0, signals)
    # PX4 logs no onboard excitation: the windows stay as the campaign timed them.
    assert [(s["manoeuvre"], s["start_us"], s["end_us"]) for s in summary] == [
        ("roll_chirp", *TAKEOFF_US),
        ("yaw_doublet", *RETURN_US),
    ]
    torque = _pyulog(log, "vehicle_torque_setpoint")
    rate = _pyulog(log, "vehicle_angular_velocity")
    rates_sp = _pyulog(log, "vehicle_rates_setpoint")
    for name, (a, b), i in (("roll_est", TAKEOFF_US, 0), ("yaw_val", RETURN_US, 2)):
        d = np.load(tmp_path / "ds" / f"{name}.npz")
        t_us = torque["timestamp"]
        sel = (t_us >= a) & (t_us <= b)
        assert sel.sum() > 200
        # 50 Hz as logged: the controller output is the torque set-point record by record
        np.testing.assert_array_equal(d["u"], torque[f"xyz[{i}]"][sel])
        np.testing.assert_allclose(d["t"], np.arange(sel.sum()) / 50.0)
        y = np.interp(t_us[sel], rate["timestamp"], rate[f"xyz[{i}]"])
        np.testing.assert_allclose(d["y"], y, rtol=0, atol=1e-7)
        assert float(d["hold_hz"]) == 50.0 and str(d["u_unit"]) == "1"
        assert np.all(d["recorded"] == 1.0) and np.all(d["exc"] == 0.0)
        assert np.ptp(d["y"]) > 0.0
        # a rate manoeuvre's reference is PX4's rate set-point, in rad/s as logged
        ref = np.interp(t_us[sel], rates_sp["timestamp"], rates_sp[("roll", "pitch", "yaw")[i]])
        np.testing.assert_allclose(d["ref"], ref, rtol=0, atol=1e-7)
        assert np.max(np.abs(d["ref"])) > 0.0


def test_a_ulog_without_the_torque_set_point_is_refused_in_one_line(tmp_path):
    mission = parse_mission(PX4_MISSION, tmp_path / "px4.toml")
    # an old PX4 log: actuator_controls_0, no vehicle_torque_setpoint
    log = DATA / "px4_cubeorange_vtol.ulg"
    with pytest.raises(FileFormatError, match="no vehicle_torque_setpoint records"):
        write_datasets(log, [Window(mission.manoeuvres[0], 0, 10**7)], mission,
                       tmp_path / "ds", 1.0, PX4().log_signals())  # fmt: skip


def test_flightlog_tables_of_a_dataflash_log_are_its_messages():
    log = DATA / "arducopter_sitl_systemid.bin"
    names = profile_by_key("arducopter").log_signals().messages()
    old = read_messages(log, names)
    new = logfiles.load(log, names).tables(names)
    assert sorted(new) == sorted(old)
    for msg, cols in old.items():
        assert sorted(new[msg]) == sorted(cols)
        for k, v in cols.items():
            np.testing.assert_array_equal(new[msg][k], v)


def test_a_hexa_sitl_campaign_cut_through_the_flightlog_gives_the_dataflash_datasets(tmp_path):
    # A campaign flown against a real hexa-sitl (started by the runner), its datasets cut
    # through logfiles.load; cut again here the way they were before, from the DataFlash
    # reader's message tables: the same windows and the same arrays, bit for bit.
    out = tmp_path / "c"
    mission = load_mission(MISSIONS / "smoke.toml")
    res = asyncio.run(run_campaign(mission, out, Options(speedup=20)))
    assert res.status == "complete"
    man = res.manifest
    signals = profile_by_key(man["autopilot"]["profile"]).log_signals()
    by_name = {m.name: m for m in mission.manoeuvres}
    flights = [f for f in man["flights"] if f.get("log")]
    assert flights
    compared = 0
    for f in flights:
        old = read_messages(out / f["log"], signals.messages())
        windows = [Window(by_name[w["manoeuvre"]], w["start_us"], w["end_us"])
                   for w in f["windows"]]  # fmt: skip
        windows = refine_windows(windows, old, signals)
        delivered, _, _ = with_delivered_controls(old, signals)
        for w in windows:
            summary = next(d for d in man["datasets"] if d["manoeuvre"] == w.manoeuvre.name)
            assert (summary["start_us"], summary["end_us"]) == (w.start_us, w.end_us)
            want = cut(delivered, w, mission.rate_hz, signals)
            got = np.load(out / "datasets" / f"{w.manoeuvre.name}.npz")
            for c in COLUMNS:
                np.testing.assert_array_equal(got[c], want[c], err_msg=c)
            compared += 1
    assert compared == len(mission.manoeuvres)
