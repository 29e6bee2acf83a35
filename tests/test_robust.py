"""Robust check: batched flights, reproducible draws, judging, executors, the command."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hexagcs.errors import UsageError
from hexagcs.robust.draws import draw
from hexagcs.robust.executor import chunk_size, run_draws
from hexagcs.robust.flight import FlightPlan, fly_chunk, vehicle_params
from hexagcs.robust.spec import DEFAULT_SPEC, load_spec, parse_distribution, parse_spec
from hexagcs.robust.summary import Criteria, clopper_pearson, summarise
from sitl.core import SimCore
from sitl.fast.batch import fly_cores
from sitl.headless import merged_params, start_in_hover

SHORT = FlightPlan(duration_s=9.0, settle_s=0.5, step_s=1.0, gap_s=0.5, pulse_s=0.4)


def _cores(n, **over):
    p = merged_params({"SIM_WIND_TURB": 0.3, **over})
    out = []
    for i in range(n):
        c = SimCore({**p, "SIM_MASS": 2.0 + 0.05 * i}, seed=i)
        start_in_hover(c, 5.0)
        out.append(c)
    return out


def test_batched_flight_is_the_single_flight():
    inputs = np.zeros((300, 10))
    inputs[:, 0] = 2  # ALT_HOLD
    inputs[:, 1] = 1  # armed
    inputs[:, 5] = 0.5  # throttle mid
    inputs[100:130, 6] = math.radians(20.0)
    inputs[100:130, 7] = 7  # a roll rate step
    alone = [c.run(inputs) for c in _cores(3)]
    batch = _cores(3)
    recs = fly_cores(batch, inputs)
    for a, b in zip(alone, recs, strict=True):
        np.testing.assert_array_equal(a, b)
    # The state carries on: a second call continues both ways alike.
    again = fly_cores(batch, inputs)
    singles = _cores(3)
    for c in singles:
        c.run(inputs)
    for c, b in zip(singles, again, strict=True):
        np.testing.assert_array_equal(c.run(inputs), b)


def test_batch_refuses_mixed_vehicles():
    from sitl.model.airframe import FRAME_PRESETS

    quad = SimCore(merged_params({"FRAME_CLASS": 1, **FRAME_PRESETS[1]}), seed=0)
    hexa = SimCore(merged_params({}), seed=0)
    with pytest.raises(ValueError, match="rotor count"):
        fly_cores([quad, hexa], np.zeros((2, 10)))


def test_spec_parsing():
    d = parse_distribution("±10%", "t")
    assert (d.kind, d.a, d.b, d.relative) == ("uniform", 0.9, 1.1, True)
    d = parse_distribution("uniform(2ms, 15ms)", "t")
    assert (d.a, d.b, d.relative) == (0.002, 0.015, False)
    assert parse_distribution("normal(100%,5%)", "t").relative
    items = parse_spec(DEFAULT_SPEC)
    assert {"SIM_MASS", "SIM_IXX", "SIM_IZZ", "SIM_ESC_DELAY"} <= {
        n for it in items for n in it.params
    }
    for bad in ("mass=nan(1,2)", "mass=uniform(2,1)", "mass=uniform(nan,1)", "foo=±1%",
                "mass=±10%; mass=±5%", "mass=uniform(1%,2)", "mass"):  # fmt: skip
        with pytest.raises(UsageError):
            parse_spec(bad)


def test_spec_file(tmp_path):
    f = tmp_path / "spread.toml"
    f.write_text('[vary]\nmass = "±5%"\nSIM_ESC_DELAY = "uniform(4ms,6ms)"\n', encoding="utf-8")
    items, text = load_spec(str(f))
    assert [i.name for i in items] == ["mass", "SIM_ESC_DELAY"] and "mass=±5%" in text
    f.write_bytes(b"\xff\xfe")
    with pytest.raises(UsageError):
        load_spec(str(f))


def test_draws_depend_only_on_seed_and_index():
    items = parse_spec(DEFAULT_SPEC)
    nominal = vehicle_params({}, {})
    a = draw(items, nominal, 5, 17)
    b = draw(items, nominal, 5, 17)
    assert a == b and a.values and a.values != draw(items, nominal, 5, 18).values
    assert draw(items, nominal, 5, 0).values == {}  # the nominal vehicle
    for v in a.values.values():
        assert math.isfinite(v)
    assert 0.9 * 2.1 <= a.values["SIM_MASS"] <= 1.1 * 2.1


def test_clopper_pearson_known_values():
    lo, hi = clopper_pearson(0, 300)
    assert lo == 0.0 and hi == pytest.approx(0.01222, abs=2e-5)  # the "rule of three"
    lo, hi = clopper_pearson(5, 100)
    assert lo == pytest.approx(0.01643, abs=2e-4) and hi == pytest.approx(0.11284, abs=2e-4)


def test_results_identical_across_chunks_and_jobs():
    items = parse_spec("mass=±10%; esc_delay=uniform(3ms,8ms); turbulence=uniform(0,0.3)")
    one, _ = run_draws({}, items, 3, 12, SHORT, jobs=1, chunk=12)
    many, stats = run_draws({}, items, 3, 12, SHORT, jobs=2, chunk=5)
    assert stats.chunks == 3 and stats.workers == 2
    assert json.dumps(one) == json.dumps(many)
    assert [r["index"] for r in one] == list(range(12))


def test_chunk_size_keeps_workers_busy():
    assert chunk_size(10_000, 2) == 64
    assert chunk_size(100, 2) == 9
    assert chunk_size(5, 8) == 8


def _judge(base, n, seed=1):
    items, _ = load_spec(None)
    rows = fly_chunk(base, items, seed, range(n), SHORT)
    return summarise(rows, Criteria(), ("roll", "pitch", "yaw"))


def test_fragile_design_fails_and_conservative_passes():
    # Rate gains three times Table 4.1's leave little phase margin: with a little more
    # propulsion delay or less inertia the rate loops ring or diverge.
    fragile = _judge({f"ATC_RAT_{a}_{k}": v for a in ("RLL", "PIT")
                      for k, v in (("P", 30.0), ("D", 60.0))}, 24)  # fmt: skip
    assert not fragile["holds"]
    assert fragile["failures"] >= 3
    assert all(w["why"] for w in fragile["worst"][:3])
    calm = _judge({f"ATC_RAT_{a}_{k}": v for a in ("RLL", "PIT")
                   for k, v in (("P", 5.0), ("D", 8.0))}, 24)  # fmt: skip
    assert calm["holds"], calm["worst"][:2]
    assert calm["failure_rate_ci"][0] == 0.0


def test_dask_local_cluster_gives_the_same_rows():
    distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")
    items = parse_spec("mass=±10%; esc_delay=uniform(3ms,8ms)")
    local, _ = run_draws({}, items, 9, 6, SHORT, jobs=1)
    # Worker threads, not processes: the same scheduler, transfer and task graph, without
    # starting three interpreters (the two-machine set-up is in docs/robust.md).
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        remote, stats = run_draws({}, items, 9, 6, SHORT, scheduler=client, chunk=2)
    assert stats.executor == "dask" and stats.chunks == 3
    assert json.dumps(local) == json.dumps(remote)


def _hexagcs(capsys, *args):
    """The ``hexagcs`` command in this process: exit code, stdout, stderr."""
    from hexagcs.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_report_and_refly(tmp_path, capsys):
    gains = tmp_path / "gains.param"
    gains.write_text("ATC_RAT_RLL_P 25\nATC_RAT_RLL_D 20\nATC_RAT_PIT_P 25\nATC_RAT_PIT_D 20\n")
    out = tmp_path / "robust"
    code, stdout, err = _hexagcs(capsys, "robust", str(gains), "--samples", "8", "--seed", "4",
                                 "--out", str(out), "--json", "--jobs", "1")  # fmt: skip
    assert code == 1, err  # does not hold
    summary = json.loads(stdout)
    assert (out / "report.md").is_file() and (out / "hist_overshoot_pct.png").stat().st_size
    rows = [json.loads(line) for line in (out / "draws.jsonl").read_text().splitlines()]
    assert len(rows) == 8
    worst = summary["worst"][0]
    assert worst["refly"].startswith(f"hexagcs sim --draw {worst['draw']}")
    code, stdout, err = _hexagcs(capsys, "sim", "--draw", worst["draw"], "--gains", str(gains),
                                 "--json")  # fmt: skip
    assert code == 0, err
    again = json.loads(stdout)
    row = next(x for x in rows if x["draw"] == worst["draw"])
    for key in ("roll_overshoot_pct", "pitch_overshoot_pct", "peak_angle_deg", "stable"):
        assert again[key] == row[key]


def test_cli_bad_input(tmp_path, capsys):
    code, _, err = _hexagcs(capsys, "robust", str(tmp_path / "missing.param"))
    assert code == 5 and err.count("\n") == 1
    gains = tmp_path / "ap.param"
    gains.write_text("ATC_RAT_RLL_FLTT 20\n")
    code, _, err = _hexagcs(capsys, "robust", str(gains), "--samples", "3")
    assert code == 2 and "hexa-sitl" in err
    gains.write_text("ATC_RAT_RLL_P 10\n")
    code, _, err = _hexagcs(capsys, "robust", str(gains), "--vary", "mass=uniform(nan,1)")
    assert code == 2 and "not a number" in err and err.count("\n") == 1
    code, _, err = _hexagcs(capsys, "sim", "--draw", "nope")
    assert code == 2 and "SEED:INDEX" in err


def test_command_runs_as_a_process(tmp_path):
    """The installed entry point, once, end to end with local worker processes."""
    gains = tmp_path / "gains.param"
    gains.write_text("ATC_RAT_RLL_P 5\nATC_RAT_RLL_D 8\nATC_RAT_PIT_P 5\nATC_RAT_PIT_D 8\n")
    r = subprocess.run(
        [sys.executable, "-m", "hexagcs.cli", "robust", str(gains), "--samples", "4", "--json"],
        capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["flyable"] == 4


@pytest.mark.parametrize(
    "text, said",
    [
        ("ATC_RAT_RLL_P -25\n", "ATC_RAT_RLL_P: -25 outside"),
        ("ATC_RAT_RLL_P 1e300\n", "ATC_RAT_RLL_P: 1e+300 outside"),
        ("ATC_RAT_RLL_P 5\nSIM_MASS 0\n", "SIM_MASS: 0 outside"),
        ("ATC_RAT_RLL_P 5\nSIM_MASS 20\n", "cannot hover"),
        ("", "no gain in it"),
        ("# nothing but a comment\nSIM_MASS 2.1\n", "no gain in it"),
    ],
)
def test_cli_refuses_gains_it_cannot_fly_before_flying(tmp_path, capsys, text, said):
    """A value out of its range, a vehicle that cannot hover or a file without a gain is one
    line and exit 5 before any worker starts (it was three chained tracebacks from a worker
    after 20 s, or "HOLD" for hexa-sitl's default gains)."""
    gains = tmp_path / "gains.param"
    gains.write_text(text)
    code, out, err = _hexagcs(capsys, "robust", str(gains), "--samples", "3", "--jobs", "1")
    assert code == 5, (out, err)
    assert err.count("\n") == 1 and said in err and str(gains) in err, err
    assert "HOLD" not in out


def test_cli_bounds_the_number_of_draws(tmp_path, capsys):
    """A billion draws is refused at once (it was memory growing until the machine killed
    the run)."""
    from hexagcs.robust.executor import MAX_SAMPLES

    gains = tmp_path / "gains.param"
    gains.write_text("ATC_RAT_RLL_P 5\n")
    code, _, err = _hexagcs(capsys, "robust", str(gains), "--samples", "1000000000")
    assert code == 2 and err.count("\n") == 1 and f"from 1 to {MAX_SAMPLES}" in err, err
    with pytest.raises(UsageError):
        run_draws({}, [], 0, MAX_SAMPLES + 1, SHORT)


def _stranger(answer: bytes | None):
    """A TCP server on 127.0.0.1 that is no Dask scheduler: it answers ``answer`` to
    whatever it receives, or accepts and stays silent (None). Its port and a stop."""
    import socket
    import threading

    srv = socket.create_server(("127.0.0.1", 0))
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if answer is not None:
                c.recv(4096)
                c.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()

    def stop():
        srv.close()
        for c in conns:
            c.close()

    return srv.getsockname()[1], stop


@pytest.mark.parametrize("kind", ["http", "silent", "refused"])
def test_scheduler_that_is_not_one_is_one_line_and_exit_9(tmp_path, capsys, kind):
    """An HTTP server (was a traceback allocating exabytes), a server that never answers
    (was a 100 s hang) and a refused connection (was 19 s and exit 1, "do not hold") are
    one line each, within the 10 s handshake deadline, with the scheduler's exit code."""
    import socket
    import time

    pytest.importorskip("distributed", reason="the cluster extra is not installed")
    from hexagcs.errors import EXIT_SCHEDULER

    gains = tmp_path / "gains.param"
    gains.write_text("ATC_RAT_RLL_P 5\n")
    stop = None
    if kind == "refused":
        with socket.socket() as s:  # a port nothing listens on once this closes
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
    else:
        answer = (
            b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" if kind == "http" else None
        )
        port, stop = _stranger(answer)
    try:
        t0 = time.monotonic()
        code, out, err = _hexagcs(capsys, "robust", str(gains), "--samples", "2",
                                  "--scheduler", f"tcp://127.0.0.1:{port}")  # fmt: skip
        elapsed = time.monotonic() - t0
    finally:
        if stop:
            stop()
    assert code == EXIT_SCHEDULER, (out, err)
    assert err.count("\n") == 1 and f"127.0.0.1:{port}" in err, err
    assert {"http": "not a Dask scheduler", "silent": "no Dask handshake within 10 s",
            "refused": "cannot reach"}[kind] in err  # fmt: skip
    assert elapsed < 30.0  # the handshake deadline is 10 s; the hang was 100 s


def test_a_real_scheduler_passes_the_probe():
    distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")
    from hexagcs.robust.executor import probe_scheduler

    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        probe_scheduler(cluster.scheduler_address)


def test_a_drawn_vehicle_at_the_top_of_its_rotors_range_is_not_flown():
    # 12 % of the rotors' range left on a nearly empty 3S pack: a draw 10 % heavier has
    # under 5 % left, where no gains hold it and a campaign refuses it; not counted.
    items, _ = load_spec("mass=±10%")
    rows = fly_chunk({"SIM_BATT_V": 10.5}, items, 1, range(40), SHORT)
    top = [r for r in rows if "rotors' range" in r.get("reason", "")]
    assert top and all(not r["feasible"] and r["values"]["SIM_MASS"] > 2.1 for r in top)
    assert any(r["feasible"] for r in rows)
    calm = fly_chunk({}, items, 1, range(10), SHORT)
    assert all(r["feasible"] for r in calm)


def test_a_drawn_vehicle_that_cannot_hold_its_weight_at_a_step_s_tilt_is_not_flown():
    # The heavy vehicle of the envelope (+30 % on 4S) lifts 1.2 times its weight at full
    # throttle; drawn 10 % heavier on propellers 3-5 % weaker, it lifts under 1.064, which
    # holds it at the 20° a verification step may tilt it: not counted against the gains.
    from hexagcs.tune.steps import STEP_TILT_DEG
    from sitl.model.plant import Plant, full_thrust_ratio, hover_failure, hover_trim

    heavy = {"SIM_MASS": 2.73, "SIM_BATT_V": 14.8}
    p = merged_params(heavy)
    lift = full_thrust_ratio(Plant.from_params(p))
    assert 1.15 < lift < 1.25
    # the ratio is where the vehicle stops hovering at all
    assert hover_failure({**p, "SIM_MASS": 2.73 * lift * 1.001})
    assert hover_trim(Plant.from_params({**p, "SIM_MASS": 2.73 * lift * 0.999})).pwm > 1995
    items, _ = load_spec("mass=uniform(109%,110%); kt=uniform(95%,96%)")
    (nominal, weak) = fly_chunk(heavy, items, 1, [0, 1], SHORT)
    assert nominal["feasible"]
    assert not weak["feasible"] and "cannot fly the steps" in weak["reason"]
    assert f"at {STEP_TILT_DEG:g}° of tilt" in weak["reason"]


def test_a_draw_that_sinks_under_the_gains_fails_though_it_stays_upright():
    # A yaw design of an autotune on the nearly empty battery (the vehicle lifts 1.07 times
    # its weight): at the output's limit through its step it took the thrust the height
    # needed, and the vehicle sank from 10 m to 0.4 m, upright and "stable"; its
    # verification flight ended on the ground. The vehicle's own yaw gains lose under 1 m.
    from hexagcs.robust.summary import judge

    yaw = {"ATC_RAT_YAW_P": 696.69, "ATC_RAT_YAW_I": 641.59, "ATC_RAT_YAW_D": 137.96,
           "ATC_RAT_YAW_MU": 0.0002416, "ATC_RAT_YAW_IMAX": 20.0}  # fmt: skip
    items, _ = load_spec("mass=const(100%)")
    (sinks,) = fly_chunk({"SIM_BATT_V": 10.5, **yaw}, items, 1, [0])
    (holds,) = fly_chunk({"SIM_BATT_V": 10.5}, items, 1, [0])
    assert sinks["stable"] and sinks["height_lost_m"] > 5.0
    assert holds["stable"] and holds["height_lost_m"] < 1.0
    crit = Criteria()
    assert judge(sinks, crit, {}) == [f"height lost {sinks['height_lost_m']:.1f} m > 2.5"]
    assert judge(holds, crit, {}) == []
    # judged on the nominal vehicle, whose verification flies the same steps: gains under
    # which it sinks do not hold, however many draws pass
    summary = summarise([sinks] + [{**holds, "index": i} for i in range(1, 200)], crit, ["yaw"])
    assert summary["pass_share"] > crit.min_share
    assert summary["nominal_sinks"] and not summary["holds"]
    assert judge({**sinks, "index": 1}, crit, {}) == []  # a drawn vehicle's is reported only
