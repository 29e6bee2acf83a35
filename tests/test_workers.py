"""How the worker pool starts its processes: fork only from a single-threaded caller."""

import subprocess
import sys
import threading

from hexagcs.workers import cpu_pool, start_method

PROBE = """
import threading, time
from hexagcs.workers import cpu_pool, start_method
print(start_method())
with cpu_pool(2) as pool:
    print(sorted(pool.map(abs, [-1, -2, -3])))
stop = threading.Event()
t = threading.Thread(target=stop.wait)
t.start()
print(start_method())
with cpu_pool(2) as pool:
    print(sorted(pool.map(abs, [-4, -5])))
stop.set()
t.join()
"""


def test_fork_only_while_the_caller_runs_one_thread():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split("\n")  # fmt: skip
    if sys.platform == "linux":
        assert out[0] == "fork"
        assert out[2] == "forkserver"
    assert out[1] == "[1, 2, 3]" and out[3] == "[4, 5]"


def test_pool_from_a_threaded_caller_works():
    # pytest's own process may run helper threads; either way the pool must work
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert start_method() != "fork"
        with cpu_pool(2) as pool:
            assert list(pool.map(abs, [-7, 8])) == [7, 8]
    finally:
        stop.set()
        t.join()
