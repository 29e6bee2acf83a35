"""The parameter protocol of hexa-sitl: list, read, set, refusals, persistence."""

from __future__ import annotations

import json
import math
import time

from conftest import M

from sitl.params import ParamStore


def _fetch_all(c, timeout: float = 10.0) -> dict[int, object]:
    c.mav.param_request_list_send(1, 1)
    got: dict[int, object] = {}
    count = None
    end = time.monotonic() + timeout
    while time.monotonic() < end and (count is None or len(got) < count):
        m = c.wait("PARAM_VALUE", timeout=1)
        if m is not None:
            got[m.param_index] = m
            count = m.param_count
    return got


def test_list_read_set(sitl) -> None:
    store = ParamStore()
    c = sitl.client()
    got = _fetch_all(c)
    assert len(got) == len(store)
    assert sorted(got) == list(range(len(store)))
    for i, m in got.items():
        p = store.decl[i]
        assert m.param_id == p.name
        assert m.param_type == (M.MAV_PARAM_TYPE_INT32 if p.integer else M.MAV_PARAM_TYPE_REAL32)
        assert math.isclose(m.param_value, p.default, rel_tol=1e-6, abs_tol=1e-6)

    # Read by name and by index.
    m = c.param_get("ATC_RAT_RLL_P")
    assert m.param_index == store.index["ATC_RAT_RLL_P"]
    c.mav.param_request_read_send(1, 1, b"", 3)
    m = c.wait("PARAM_VALUE", lambda m: m.param_index == 3)
    assert m.param_id == store.decl[3].name
    # Unknown name: no answer.
    c.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == "NO_SUCH_PARAM", 1.0) is None

    # Accepted set: echo with the new value, float32-exact decimal kept.
    m = c.param_set("ATC_RAT_RLL_P", 0.1)
    assert abs(m.param_value - 0.1) < 1e-6
    # Integer parameter set as INT32 and as REAL32 (what MAVProxy does after an FTP fetch).
    m = c.param_set("LOG_DISARMED", 1, M.MAV_PARAM_TYPE_INT32)
    assert m.param_value == 1 and m.param_type == M.MAV_PARAM_TYPE_INT32
    assert c.param_set("LOG_DISARMED", 0).param_value == 0


def test_refusals(sitl) -> None:
    store = ParamStore()
    c = sitl.client()
    p = store.by_name["ATC_RAT_RLL_P"]
    cases = [
        ("ATC_RAT_RLL_P", p.max * 10 + 1, M.MAV_PARAM_TYPE_REAL32, "outside"),
        ("ATC_RAT_RLL_P", float("nan"), M.MAV_PARAM_TYPE_REAL32, "finite"),
        ("ATC_RAT_RLL_P", float("inf"), M.MAV_PARAM_TYPE_REAL32, "finite"),
        ("ATC_RAT_RLL_P", 0.2, M.MAV_PARAM_TYPE_INT32, "float parameter"),
        ("ATC_RAT_RLL_P", 0.2, M.MAV_PARAM_TYPE_REAL64, "bad param_type"),
        ("LOG_DISARMED", 0.5, M.MAV_PARAM_TYPE_REAL32, "integer"),
        ("LOG_DISARMED", 0.5, M.MAV_PARAM_TYPE_INT32, "integer"),
    ]
    for name, value, ptype, why in cases:
        c.texts.clear()
        m = c.param_set(name, value, ptype)
        assert m is not None, (name, value)
        assert m.param_value == store.by_name[name].default, (name, value, m)
        assert c.wait_text(why) is not None, (name, value, c.texts)
    # Unknown name: a STATUSTEXT, no PARAM_VALUE.
    c.texts.clear()
    c.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert c.wait_text("unknown parameter") is not None
    # Wrong target system: ignored.
    c.mav.param_set_send(42, 1, b"ATC_RAT_RLL_P", 0.15, M.MAV_PARAM_TYPE_REAL32)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == "ATC_RAT_RLL_P", 1.0) is None
    sys_status = c.wait("SYS_STATUS")
    assert sys_status.errors_count3 >= len(cases) + 1  # refused values counted


def test_persistence_and_corrupt_file(start_sitl, tmp_path) -> None:
    state = tmp_path / "vehicle"
    s = start_sitl(state_dir=state)
    c = s.client()
    assert abs(c.param_set("ATC_RAT_RLL_P", 0.123).param_value - 0.123) < 1e-6
    assert c.param_set("LOG_FILE_MAX", 7, M.MAV_PARAM_TYPE_INT32).param_value == 7
    assert s.stop() == 0
    saved = json.loads((state / "params.json").read_text())
    assert saved["ATC_RAT_RLL_P"] == 0.123 and saved["LOG_FILE_MAX"] == 7

    s = start_sitl(state_dir=state)
    c = s.client()
    assert abs(c.param_get("ATC_RAT_RLL_P").param_value - 0.123) < 1e-6
    # Storage commands: reset to defaults, then reload what was saved.
    r = c.command(M.MAV_CMD_PREFLIGHT_STORAGE, 2)
    assert r.result == M.MAV_RESULT_ACCEPTED
    assert c.param_get("LOG_FILE_MAX").param_value == ParamStore().by_name["LOG_FILE_MAX"].default
    assert s.stop() == 0

    (state / "params.json").write_text("{ this is not json")
    # Temporaries a process killed mid-write leaves; the next start removes them.
    (state / "logs").mkdir(exist_ok=True)
    stale = [
        state / ".params.json.k9x2_q",
        state / ".signing.json.0abc",
        state / "logs" / ".LASTLOG.TXT.zz",
    ]
    for f in stale:
        f.write_text("{half a file")
    s = start_sitl(state_dir=state)
    c = s.client()
    assert c.wait_text("corrupt") is not None
    assert "corrupt" in s.stderr()
    assert [f.name for f in stale if f.exists()] == []
    assert (state / "params.json.corrupt").exists()
    default = ParamStore().by_name["ATC_RAT_RLL_P"].default
    assert abs(c.param_get("ATC_RAT_RLL_P").param_value - default) < 1e-6
    # Setting a value writes a fresh, valid file.
    c.param_set("ATC_RAT_RLL_P", 0.11)
    assert json.loads((state / "params.json").read_text())["ATC_RAT_RLL_P"] == 0.11


def test_frame_option_sets_frame_class(start_sitl) -> None:
    s = start_sitl("--frame", "octa")
    c = s.client()
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.type == M.MAV_TYPE_OCTOROTOR
    assert c.param_get("FRAME_CLASS").param_value == 3


def test_values_that_break_the_vehicle_are_refused(sitl) -> None:
    c = sitl.client()
    store = ParamStore()
    mass = store.by_name["SIM_MASS"].default
    c.param_set("SIM_MASS", 20.0)
    assert c.wait_text("cannot hover") is not None, c.texts
    assert abs(c.param_get("SIM_MASS").param_value - mass) < 1e-6
    c.takeoff(climb_s=2.0)
    p_default = store.by_name["ATC_RAT_RLL_P"].default
    d_default = store.by_name["ATC_RAT_RLL_D"].default
    for name, value, old in (
        ("ATC_RAT_RLL_D", 0.0, d_default),
        ("ATC_RAT_RLL_P", 1000.0, p_default),
    ):
        c.texts.clear()
        m = c.param_set(name, value)
        assert m is not None and abs(m.param_value - old) < 1e-6, (name, m)
        assert c.wait_text("refused while armed") is not None, (name, c.texts)
    m = c.param_set("ATC_RAT_RLL_P", 1.5 * p_default)
    assert abs(m.param_value - 1.5 * p_default) < 1e-4
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert abs(c.wait("ATTITUDE").roll) < 0.2
    assert c.wait("SYS_STATUS").errors_count3 >= 3


def test_stored_state_that_cannot_hover_starts_with_defaults(start_sitl, tmp_path) -> None:
    state = tmp_path / "vehicle"
    state.mkdir()
    (state / "params.json").write_text(json.dumps({"SIM_MASS": 20.0, "ATC_RAT_RLL_P": 12.0}))
    s = start_sitl(state_dir=state)
    c = s.client()
    assert c.wait_text("cannot hover") is not None, c.texts
    lines = [ln for ln in s.stderr().splitlines() if "cannot hover" in ln]
    assert len(lines) == 1 and "SIM_MASS 20 -> 2.1" in lines[0], s.stderr()
    assert abs(c.param_get("SIM_MASS").param_value - 2.1) < 1e-6
    assert abs(c.param_get("ATC_RAT_RLL_P").param_value - 12.0) < 1e-6  # the rest is kept
    saved = json.loads((state / "params.json").read_text())
    assert saved["SIM_MASS"] == 2.1 and saved["ATC_RAT_RLL_P"] == 12.0
    c.takeoff(climb_s=2.0)
    assert c.wait("VFR_HUD", lambda m: m.alt > 1.0, 5) is not None
