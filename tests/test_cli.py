"""The ``hexagcs`` command line: which command modules a command line imports."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from hexagcs import cli


def test_command_table_is_what_the_modules_register():
    for modname, commands in cli._COMMAND_MODULES.items():
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(modname).register(sub)
        assert tuple(sub.choices) == commands, modname


@pytest.mark.parametrize(
    ("argv", "command"),
    [
        (["ident", "x.bin"], "ident"),
        (["--connect", "udpin:0.0.0.0:14550", "status"], "status"),
        (["--signing-key-file", "k", "--json", "params", "get", "X"], "params"),
        (["--json"], None),
        (["--", "sim"], "sim"),
        ([], None),
    ],
)
def test_command_in(argv, command):
    assert cli.command_in(argv) == command


def test_a_command_imports_only_its_own_module():
    code = (
        "import sys; from hexagcs import cli; p = cli.build_parser(['status']); "
        "print(sorted(m for m in cli._COMMAND_MODULES if m in sys.modules)); "
        "print(sorted(p._subparsers._group_actions[0].choices))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imported, commands = out.stdout.splitlines()
    assert imported == "['hexagcs.corecli']"
    assert "'status'" in commands and "'ident'" not in commands


def test_help_and_unknown_commands_see_every_command(capsys):
    parser = cli.build_parser(["nosuch"])
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["nosuch"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "nosuch" in err and "ident" in err and "fly" in err
