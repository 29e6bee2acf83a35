"""Ground-side MAVLink 2 signing: ``hexagcs --signing-key-file`` and ``hexagcs signing``.

Against real hexa-sitl processes. hexagcs runs through ``hexagcs.cli.main`` in this
process: each run opens its own socket and link as a separate ``hexagcs`` process would,
without seconds of imports per run.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import Sitl

from hexagcs import cli
from hexagcs.errors import EXIT_FILE, EXIT_SIGNING, FileFormatError
from hexagcs.link import signing
from sitl.link.signing import key_from_text

PASSPHRASE = "correct horse battery staple"


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Runs without --no-tlog write their .tlog to ./hexagcs-logs: keep them out of the tree.
    monkeypatch.chdir(tmp_path)


def _hexagcs(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    """One ``hexagcs ARGS`` run: exit code, stdout, stderr."""
    code = cli.main([*args])
    out, err = capsys.readouterr()
    return code, out, err


def _address(s: Sitl) -> str:
    return f"udpout:127.0.0.1:{s.port}"


def _first(capsys: pytest.CaptureFixture, s: Sitl, *key_args: str) -> None:
    """Wait for the vehicle (its first start compiles the flight kernel)."""
    s.wait_listening()
    code, _, err = _hexagcs(
        capsys, *key_args, "--connect", _address(s), "status", "--no-tlog", "--timeout", "30"
    )
    assert code == 0, err + s.stderr()


def test_key_files_read_as_the_vehicle_reads_them(tmp_path: Path, capsys) -> None:
    raw = bytes(range(32))
    files = {
        "hex.txt": raw.hex().upper() + "\n",
        "raw.bin": raw,
        "phrase.txt": PASSPHRASE + "\n",
    }
    for name, content in files.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        assert signing.load_key_file(path) == key_from_text(path.read_bytes())
    assert signing.load_key_file(tmp_path / "phrase.txt") == signing.passphrase_key(PASSPHRASE)
    assert signing.passphrase_key(PASSPHRASE) == hashlib.sha256(PASSPHRASE.encode()).digest()
    (tmp_path / "empty.txt").write_text("\n")
    for bad in ("empty.txt", "missing.txt"):
        with pytest.raises(FileFormatError):
            signing.load_key_file(tmp_path / bad)
        code, _, err = _hexagcs(capsys, "--signing-key-file", str(tmp_path / bad), "status")
        assert code == EXIT_FILE and err.count("\n") == 1 and bad in err

    code, out, _ = _hexagcs(capsys, "signing", "keygen", str(tmp_path / "new.key"), "--json")
    assert code == 0
    key = signing.load_key_file(tmp_path / "new.key")
    assert json.loads(out)["key_fingerprint"] == signing.fingerprint(key)
    assert (tmp_path / "new.key").stat().st_mode & 0o077 == 0
    code, _, err = _hexagcs(capsys, "signing", "keygen", str(tmp_path / "new.key"))
    assert code == EXIT_FILE and "not overwritten" in err
    assert signing.load_key_file(tmp_path / "new.key") == key


def test_signed_vehicle_obeys_the_key_and_refuses_the_others(
    start_sitl, tmp_path: Path, capsys
) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text(PASSPHRASE + "\n")
    wrong_file = tmp_path / "wrong.txt"
    wrong_file.write_text("not the passphrase\n")
    s = start_sitl("--signing-key-file", str(key_file))
    _first(capsys, s)
    at = ("--connect", _address(s))
    keyed = ("--signing-key-file", str(key_file), *at)

    # Without the key: reading works, changing is refused in one line, quickly.
    assert _hexagcs(capsys, *at, "status", "--no-tlog")[0] == 0
    for key_args, why in (
        ((), "--signing-key-file KEY"),
        (("--signing-key-file", str(wrong_file)), "another key"),
    ):
        for command in (("params", "set", "ATC_RAT_RLL_P", "0.2"), ("arm",), ("signing", "status")):
            t0 = time.monotonic()
            code, _, err = _hexagcs(capsys, *key_args, *at, *command, "--no-tlog")
            assert code == EXIT_SIGNING, (command, err)
            assert err.count("\n") == 1 and why in err, err
            assert time.monotonic() - t0 < 15

    # With the key: everything.
    code, out, err = _hexagcs(capsys, *keyed, "signing", "status", "--json")
    assert code == 0, err
    state = json.loads(out)
    assert state["vehicle_signs"] and state["vehicle_key_matches"] and state["commands_answered"]
    assert state["key_fingerprint"] == signing.fingerprint(signing.load_key_file(key_file))
    code, out, err = _hexagcs(
        capsys, *keyed, "params", "set", "ATC_RAT_RLL_P", "0.2", "--json", "--no-tlog"
    )
    assert code == 0 and abs(json.loads(out)["value"] - 0.2) < 1e-6, err
    assert _hexagcs(capsys, *keyed, "mode", "STABILIZE", "--no-tlog")[0] == 0
    code, out, err = _hexagcs(capsys, *keyed, "arm", "--no-tlog")
    assert (code, out.strip()) == (0, "armed"), err
    code, out, err = _hexagcs(capsys, *keyed, "disarm", "--force", "--no-tlog")
    assert (code, out.strip()) == (0, "disarmed"), err
    # Reading needs no key; the option also works after the command (hexagcs fly takes it).
    code, out, err = _hexagcs(capsys, *at, "params", "get", "ATC_RAT_RLL_P", "--json", "--no-tlog")
    assert code == 0 and abs(json.loads(out)["value"] - 0.2) < 1e-6
    code, _, err = _hexagcs(
        capsys, *at, "mode", "ALT_HOLD", "--signing-key-file", str(key_file), "--no-tlog"
    )
    assert code == 0, err
    args = cli.build_parser().parse_args(["fly", "--signing-key-file", str(key_file)])
    assert args.signing_key_file == key_file


def test_signing_set_up_changed_and_removed_from_hexagcs(
    start_sitl, tmp_path: Path, capsys
) -> None:
    key_file = tmp_path / "key.txt"
    assert _hexagcs(capsys, "signing", "keygen", str(key_file))[0] == 0
    state = tmp_path / "vehicle"
    s = start_sitl(state_dir=state)
    _first(capsys, s)
    at = ("--connect", _address(s))
    keyed = ("--signing-key-file", str(key_file), *at)
    set_p = ("params", "set", "ATC_RAT_RLL_P")

    code, out, err = _hexagcs(capsys, *at, "signing", "setup", "--key-file", str(key_file))
    assert code == 0 and "signing set up" in out and "signs with our key" in out, out + err
    assert _hexagcs(capsys, *at, *set_p, "0.21", "--no-tlog")[0] == EXIT_SIGNING
    assert _hexagcs(capsys, *keyed, *set_p, "0.22", "--no-tlog")[0] == 0

    # The key outlives a restart, and hexagcs follows the vehicle's clock across it.
    assert s.stop() == 0
    s = start_sitl(state_dir=state)
    at = ("--connect", _address(s))
    keyed = ("--signing-key-file", str(key_file), *at)
    _first(capsys, s, "--signing-key-file", str(key_file))
    assert _hexagcs(capsys, *keyed, *set_p, "0.23", "--no-tlog")[0] == 0
    assert _hexagcs(capsys, *at, *set_p, "0.24", "--no-tlog")[0] == EXIT_SIGNING

    # A new key, set up with the current one; then the old one is refused.
    code, _, err = _hexagcs(capsys, *keyed, "signing", "setup", PASSPHRASE, "--no-tlog")
    assert code == 0, err
    phrase_file = tmp_path / "phrase.txt"
    phrase_file.write_text(PASSPHRASE + "\n")
    assert _hexagcs(capsys, *keyed, *set_p, "0.25", "--no-tlog")[0] == EXIT_SIGNING
    by_phrase = ("--signing-key-file", str(phrase_file), *at)
    assert _hexagcs(capsys, *by_phrase, *set_p, "0.26", "--no-tlog")[0] == 0
    # Setting up needs the current key: without it the vehicle keeps its own.
    code, _, err = _hexagcs(
        capsys, *at, "signing", "setup", "--key-file", str(key_file), "--no-tlog"
    )
    assert code == EXIT_SIGNING and err.count("\n") == 1, err
    assert _hexagcs(capsys, *by_phrase, *set_p, "0.27", "--no-tlog")[0] == 0

    code, out, err = _hexagcs(capsys, *by_phrase, "signing", "remove", "--no-tlog")
    assert code == 0 and "does not sign" in out, out + err
    assert not (state / "signing.json").exists()
    code, out, _ = _hexagcs(capsys, *at, *set_p, "0.28", "--json", "--no-tlog")
    assert code == 0 and abs(json.loads(out)["value"] - 0.28) < 1e-6


@pytest.fixture
def signing_default() -> Iterator[None]:
    yield
    signing.use_by_default(None)


def test_terminal_ui_signs_with_the_key(start_sitl, tmp_path: Path, signing_default) -> None:
    from test_tui_support import SIZE, address_of, connected, run

    from hexagcs.tui.app import HexaApp

    key_file = tmp_path / "key.txt"
    key_file.write_text(PASSPHRASE + "\n")
    sitl = start_sitl("--signing-key-file", str(key_file), speedup=5)
    # What ``hexagcs --signing-key-file KEY fly`` does before starting the app.
    signing.use_by_default(signing.load_key_file(key_file))
    app = HexaApp(address_of(sitl))

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot)
            v = app.vehicle
            assert v.conn.signing.key == signing.passphrase_key(PASSPHRASE)
            assert abs(await v.param.set("ATC_RAT_RLL_P", 0.21) - 0.21) < 1e-6
            assert v.conn.signing.vehicle_key_matches

    run(body())


def test_campaign_with_the_key_on_a_signed_vehicle(start_sitl, tmp_path: Path, capsys) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text(PASSPHRASE + "\n")
    s = start_sitl("--signing-key-file", str(key_file), speedup=20)
    _first(capsys, s)
    mission = Path(__file__).parent.parent / "missions" / "smoke.toml"
    out = tmp_path / "campaign"
    code, stdout, err = _hexagcs(
        capsys,
        *("--signing-key-file", str(key_file), "--connect", _address(s)),
        *("campaign", "run", str(mission), "--out", str(out), "--json"),
    )
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["status"] == "complete" and summary["done"] == ["roll_chirp", "roll_doublet"]
