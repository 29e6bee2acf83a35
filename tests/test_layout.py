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
FORMAT_READERS = ("logfiles/dataflash.py", "logfiles/ulog.py")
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
