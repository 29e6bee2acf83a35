"""sitl: the simulated vehicle. Physics, sensors, flight software, onboard log and MAVLink link.

This package never imports :mod:`hexagcs`.
"""

import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def numba_cache_dir(root: Path, base: Path) -> Path:
    """Where the compiled kernels of the package at ``root`` are cached: a folder of
    ``base`` named by a hash of every source file under ``root``.

    numba keys its on-disk cache on the source file of each compiled function, not on the
    functions it calls in other modules: after an update that changed a callee (the rate
    PID, called by the physics kernel), the kernel's stale cache was loaded and hexa-sitl
    went silent. Keyed on all the sources, an update compiles afresh.
    """
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return base / f"sitl-{digest.hexdigest()[:16]}"


def _user_cache() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hexagcs" / "numba"


# Before numba is imported (hexa-sitl imports this first); a NUMBA_CACHE_DIR the user set wins.
if "NUMBA_CACHE_DIR" not in os.environ:
    try:
        os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir(Path(__file__).parent, _user_cache()))
    except OSError:
        pass  # an unreadable tree or no home: numba's own cache beside the sources
