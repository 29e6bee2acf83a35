"""The package's layout: what differs per autopilot lives under ``hexagcs/autopilots/``, and no
module reaches into another's private names."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import hexagcs

ROOT = Path(hexagcs.__file__).parent
#: Every spelling of an autopilot's key or name, and the kinds of log an autopilot writes.
AUTOPILOT_NAMES = {"hexa-sitl", "hexa_sitl", "arducopter", "ArduCopter", "ArduPilot", "px4", "PX4"}
LOG_KINDS = {"dataflash", "ulog"}
#: The readers of one log format each: they name the firmware that writes it when they
#: decode a log's provenance (``Provenance.autopilot``, ArduPilot's vehicle flavours).
FORMAT_READERS = ("logfiles/dataflash.py", "logfiles/dataflash_meta.py", "logfiles/ulog.py")
#: How an autopilot's parameters are spelt (``INS_GYRO_FILTER``, ``IMU_DGYRO_CUTOFF``).
PARAMETER = re.compile(r"[A-Z][A-Z0-9]*_[A-Z0-9_]+")
#: The packages that ask a profile for every parameter they read (``FilterModel``).
ASK_THE_PROFILE = ("filters/",)


def _modules(outside: str | None = None):
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if outside is None or not rel.startswith(outside):
            yield rel, ast.parse(path.read_text(encoding="utf-8"), rel)


def _text_constants(tree: ast.AST):
    """String constants used as values (docstrings and f-string text left out)."""
    docs = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            docs.add(id(body[0].value))
        if isinstance(node, ast.JoinedStr):
            docs.update(id(v) for v in node.values)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node


def test_no_code_outside_autopilots_names_an_autopilot():
    found = [
        f"{rel}:{node.lineno}: {node.value!r}"
        for rel, tree in _modules(outside="autopilots/")
        if rel not in FORMAT_READERS
        for node in _text_constants(tree)
        if node.value in AUTOPILOT_NAMES
    ]
    assert found == []


def test_no_code_outside_autopilots_branches_on_the_kind_of_log():
    found = []
    for rel, tree in _modules(outside="autopilots/"):
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            if any(isinstance(s, ast.Constant) and s.value in LOG_KINDS for s in sides) or any(
                isinstance(s, (ast.Dict, ast.Set, ast.Tuple))
                and any(isinstance(e, ast.Constant) and e.value in LOG_KINDS for e in ast.walk(s))
                for s in sides
            ):
                found.append(f"{rel}:{node.lineno}")
    assert found == []


def test_the_filters_name_no_autopilot_parameter():
    # each autopilot's filter chain is built from its parameters by its profile's
    # FilterModel; the filters package keeps the maths and asks for the rest
    found = [
        f"{rel}:{node.lineno}: {node.value!r}"
        for rel, tree in _modules()
        if rel.startswith(ASK_THE_PROFILE)
        for node in _text_constants(tree)
        if PARAMETER.fullmatch(node.value)
    ]
    assert found == []


def test_no_module_imports_another_modules_private_names():
    found = []
    for rel, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module != "__future__":
                private_module = any(p.startswith("_") for p in node.module.split("."))
                names = [
                    a.name
                    for a in node.names
                    if a.name.startswith("_") and not a.name.endswith("__")
                ]
                if private_module or names:
                    found.append(f"{rel}:{node.lineno}: from {node.module} import {names or '…'}")
    assert found == []


def test_no_module_is_over_800_lines():
    long = {
        rel: n
        for rel, _ in _modules()
        if (n := len((ROOT / rel).read_text(encoding="utf-8").splitlines())) > 800
    }
    assert long == {}


#: hexa-sitl's profile, its loop model and its log signals: the names a default to it uses.
HEXA_SITL_NAMES = {"HexaSitl", "HexaSitlLoop", "HEXA_SITL_SIGNALS"}
#: Defaults to no vehicle in particular: a caller passes the profile, its loop or signals.
DEFAULT_CALLS = {"OnboardLoop", "local_vehicle", *HEXA_SITL_NAMES}
#: The places outside ``autopilots/`` that may name hexa-sitl, and why; nothing else joins.
HEXA_SITL_ALLOWED = {
    # the vehicle hexagcs flies when no --connect is given, and its flight software flown
    # in this process (headless campaigns): hexa-sitl by definition
    "campaigns/headless.py": "the headless campaign flies hexa-sitl's flight software",
    "campaigns/cli.py": "campaign check without --connect holds a mission to the local vehicle",
    "campaigns/mission.py": "Manoeuvre.sid_axis numbers a manoeuvre with the local vehicle's "
    "SID_AXIS codes (its onboard excitation and the headless runs); check_params_sitl "
    "holds a mission to the local vehicle's parameters",
    # a field default of a dataclass, not a fallback: OnboardLoop() is the thesis's loop
    # (60 Hz, ±100 %, Tf = 2/60 s), which hexa-sitl flies; a vehicle's own comes from
    # Profile.tuning_loop and every caller in hexagcs passes it
    "tune/checks.py": "OnboardLoop's field defaults are the thesis's loop, hexa-sitl's",
    # the robust check flies drawn vehicles through the simulator's own flight software
    "robust/gains.py": "the robust flights fly the local vehicle's rate loop; gains of another "
    "autopilot are refused there",
}


def _hexa_sitl_defaults(rel: str, tree: ast.AST) -> list[str]:
    """Where ``tree`` imports hexa-sitl's profile modules or names, or calls OnboardLoop()
    without arguments or local_vehicle() (as a default or an ``or`` fallback)."""
    found = []
    for node in ast.walk(tree):
        where = f"{rel}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module.startswith("hexagcs.autopilots.hexa_sitl"):
                found.append(f"{where}: from {node.module} import …")
            found += [f"{where}: imports {a.name}" for a in node.names
                      if a.name in DEFAULT_CALLS - {"OnboardLoop"}]  # fmt: skip
        elif isinstance(node, ast.Import):
            found += [f"{where}: import {a.name}" for a in node.names
                      if a.name.startswith("hexagcs.autopilots.hexa_sitl")]  # fmt: skip
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)
            if name == "OnboardLoop" and not node.args and not node.keywords:
                found.append(f"{where}: OnboardLoop()")
            elif name in DEFAULT_CALLS - {"OnboardLoop"}:
                found.append(f"{where}: {name}()")
        elif isinstance(node, ast.Name) and node.id in HEXA_SITL_NAMES:
            found.append(f"{where}: {node.id}")
    return found


def test_nothing_outside_autopilots_defaults_to_hexa_sitl():
    # Such a default outside autopilots/ is a tuning core or campaign step that assumes
    # hexa-sitl where the caller should pass its vehicle's profile, loop model or signals.
    found = [
        hit
        for rel, tree in _modules(outside="autopilots/")
        if rel not in HEXA_SITL_ALLOWED
        for hit in _hexa_sitl_defaults(rel, tree)
    ]
    assert found == []
    assert set(HEXA_SITL_ALLOWED) <= {rel for rel, _ in _modules(outside="autopilots/")}


def test_the_hexa_sitl_check_sees_each_kind_of_default():
    bad = (
        "from hexagcs.autopilots.hexa_sitl.signals import HEXA_SITL_SIGNALS\n"
        "import hexagcs.autopilots.hexa_sitl.controller\n"
        "from hexagcs.autopilots import HexaSitl, local_vehicle\n"
        "def cut(log, signals=HEXA_SITL_SIGNALS, loop=None):\n"
        "    loop = loop or OnboardLoop()\n"
        "    return loop or HexaSitl(), local_vehicle().loop_model(), OnboardLoop(rate_hz=400)\n"
    )
    hits = _hexa_sitl_defaults("bad.py", ast.parse(bad))
    assert hits == [
        "bad.py:1: from hexagcs.autopilots.hexa_sitl.signals import …",
        "bad.py:1: imports HEXA_SITL_SIGNALS",
        "bad.py:2: import hexagcs.autopilots.hexa_sitl.controller",
        "bad.py:3: imports HexaSitl",
        "bad.py:3: imports local_vehicle",
        "bad.py:4: HEXA_SITL_SIGNALS",
        "bad.py:5: OnboardLoop()",
        "bad.py:6: HexaSitl()",
        "bad.py:6: HexaSitl",
        "bad.py:6: local_vehicle()",
    ]
