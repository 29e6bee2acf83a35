"""Headless simulation speed: physics ≥ 500 Hz, control at 60 Hz, sensors and log on.

Prints one JSON object: rtf (simulated seconds per wall second, median of repeats),
us_per_step (wall µs per physics step), physics_hz, control_hz, and the baseline of the
readable reference physics (vector form, one RK4 step) measured in the same process; on a
machine others load, the CPU-time figures: rtf_cpu (the same runs per CPU second of this
process) and kernel_cpu_us_per_step (the compiled flight kernel alone, hovering with noise,
no log: the hot loop, median of repeats). ``--set NAME=VALUE`` flies with a parameter other
than its default (the IMU's vibration and filters, say).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from sitl.core import SimCore
from sitl.fast import layout as L
from sitl.headless import Scenario, merged_params, run_scenario
from sitl.model import rigid_body


def chirp_sticks(t: np.ndarray) -> np.ndarray:
    s = np.zeros((len(t), 4))
    s[:, 0] = 0.4 * np.sin(2 * np.pi * (0.1 + 0.01 * t) * t)
    s[:, 3] = 0.5
    return s


def measure(duration: float, log_dir: Path, params: dict | None = None) -> float:
    sc = Scenario(
        duration=duration,
        params=params or {},
        start_altitude=10,
        sticks=chirp_sticks,
        seed=1,
        log_path=log_dir / "bench.bin",
    )
    t0, c0 = time.perf_counter(), time.process_time()
    run_scenario(sc)
    return duration / (time.perf_counter() - t0), duration / (time.process_time() - c0)


def kernel_cpu_us(params: dict, seconds: float = 60.0) -> float:
    """CPU µs per physics step of the flight kernel alone: hover, noise on, no log."""
    core = SimCore(params, seed=1)
    n = int(seconds * core.control_hz)
    inputs = np.zeros((n, L.IN_SIZE))
    inputs[:, L.IN_ARMED] = 1.0
    inputs[:, L.IN_MODE] = 2  # ALT_HOLD from the ground: take off, hold
    inputs[:, L.IN_THR] = 0.5
    inputs[: n // 10, L.IN_THR] = 0.8
    core.run(inputs[:60])  # compile
    c0 = time.process_time()
    core.run(inputs)
    return (time.process_time() - c0) / (n * core.nsub) * 1e6


def reference_step_us(params: dict, steps: int = 300) -> float:
    core = SimCore(params)
    x = np.zeros(12 + core.n_rotors)
    x[2] = -10
    x[12:] = core.trim.omega
    volts = np.full(core.n_rotors, core.trim.voltage)
    wind = np.zeros(3)
    t0 = time.perf_counter()
    for _ in range(steps):
        x = rigid_body.rk4_step(core.plant, x, volts, wind, core.dt)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print JSON only")
    ap.add_argument("--duration", type=float, default=600.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter other than its default (repeatable), e.g. SIM_VIB_MOT_MAX=20",
    )
    args = ap.parse_args()
    extra = {}
    for item in args.set:
        name, _, value = item.partition("=")
        extra[name] = float(value)
    params = merged_params(extra)
    core = SimCore(params)
    with tempfile.TemporaryDirectory() as d:
        measure(5.0, Path(d), extra)  # compile and warm caches
        runs = [measure(args.duration, Path(d), extra) for _ in range(args.repeats)]
        log_bytes = (Path(d) / "bench.bin").stat().st_size
    rtfs = [r[0] for r in runs]
    rtf = statistics.median(rtfs)
    kernel_us = statistics.median(kernel_cpu_us(params) for _ in range(args.repeats))
    physics_hz = core.control_hz * core.nsub
    ref_us = reference_step_us(params)
    out = {
        "rtf": round(rtf, 1),
        "rtf_runs": [round(r, 1) for r in rtfs],
        "us_per_step": round(1e6 / (rtf * physics_hz), 3),
        "rtf_cpu": round(statistics.median(r[1] for r in runs), 1),
        "kernel_cpu_us_per_step": round(kernel_us, 3),
        "physics_hz": physics_hz,
        "control_hz": core.control_hz,
        "sensors": True,
        "params": extra,
        "log_bytes_per_sim_s": round(log_bytes / args.duration),
        "reference_rk4_us_per_step": round(ref_us, 1),
        "speedup_vs_reference": round(ref_us / (1e6 / (rtf * physics_hz)), 1),
    }
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
