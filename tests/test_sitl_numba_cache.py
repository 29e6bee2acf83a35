"""hexa-sitl's compiled kernels are cached under a folder named by all of its sources, so
that an update of any module (a callee in another file than the kernel) compiles afresh."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import sitl
from sitl import numba_cache_dir


def test_the_cache_folder_follows_every_source(tmp_path):
    root = tmp_path / "pkg"
    (root / "flight").mkdir(parents=True)
    (root / "kernel.py").write_text("def step(): return pid()\n")
    (root / "flight" / "pid.py").write_text("def pid(): return 1\n")
    first = numba_cache_dir(root, tmp_path / "cache")
    assert first.parent == tmp_path / "cache" and first == numba_cache_dir(root, tmp_path / "cache")
    # the callee changes, the kernel's file does not: another folder
    (root / "flight" / "pid.py").write_text("def pid(): return 2\n")
    second = numba_cache_dir(root, tmp_path / "cache")
    assert second != first
    (root / "flight" / "pid.py").write_text("def pid(): return 1\n")
    assert numba_cache_dir(root, tmp_path / "cache") == first


def test_hexa_sitl_sets_the_cache_folder_unless_the_user_did(tmp_path):
    code = "import os, sitl; print(os.environ['NUMBA_CACHE_DIR'])"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    want = numba_cache_dir(Path(sitl.__file__).parent, tmp_path / "hexagcs" / "numba")
    assert out.returncode == 0 and out.stdout.strip() == str(want), out.stderr
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == str(tmp_path / "mine")
