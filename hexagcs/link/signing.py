"""MAVLink 2 signing on the ground side: keys, what we sign with, what the vehicle signs.

hexagcs signs as MAVProxy's ``signing`` module does (pymavlink's ``setup_signing(key,
sign_outgoing=True)``): every frame it sends carries a signature made with the 32-byte
key, a link id and a timestamp in 10 µs units since 2015-01-01 that never goes back. Two
differences from plain pymavlink, both for vehicles that check timestamps per stream:
the link id is drawn at random per connection, so that two hexagcs processes (a terminal
UI and a command, both system 255 component 190) are two streams and not one whose
timestamps interleave; and the timestamp follows the wall clock and the vehicle's own
signed frames instead of counting packets, so that a long session is never more than a
minute behind the vehicle and a vehicle restarted with a higher floor is followed at once.

Key files are read exactly as ``hexa-sitl --signing-key-file`` reads them (64 hex
digits, 32 raw bytes, or a passphrase hashed with SHA-256 like MAVProxy's
``signing setup PASSPHRASE``).

The signature of the vehicle's HEARTBEAT and COMMAND_ACK is checked against our key so that a command
the vehicle ignores can be explained (:meth:`SigningState.refusal`): hexagcs still reads
unsigned vehicles, as MAVProxy does with ``allow_unsigned``.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from hexagcs.errors import FileFormatError
from sitl.link.signing import key_from_text, now_timestamp, signature_timestamp, signed_with

__all__ = [
    "SigningState",
    "default_key",
    "fingerprint",
    "load_key_file",
    "new_link_id",
    "now_timestamp",
    "passphrase_key",
    "use_by_default",
    "write_new_key_file",
]

_default_key: bytes | None = None


def use_by_default(key: bytes | None) -> None:
    """Sign every connection opened without an explicit key with ``key`` (None: none).

    The command line sets it from ``--signing-key-file`` so that every command, the
    terminal UI and the campaign runner sign without each passing the key along.
    """
    global _default_key
    _default_key = key


def default_key() -> bytes | None:
    """The key set by :func:`use_by_default` (None when hexagcs does not sign)."""
    return _default_key


def load_key_file(path: str | os.PathLike) -> bytes:
    """The 32-byte key of a key file, read as ``hexa-sitl --signing-key-file`` reads it.

    Raises
    ------
    FileFormatError
        When the file cannot be read or is empty.
    """
    try:
        return key_from_text(Path(path).read_bytes())
    except OSError as exc:
        raise FileFormatError(f"{path}: {exc.strerror or exc}") from exc
    except ValueError as exc:
        raise FileFormatError(f"{path}: {exc}") from exc


def passphrase_key(passphrase: str) -> bytes:
    """The key of a passphrase: SHA-256 of its UTF-8 bytes, as MAVProxy's ``signing setup``."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def fingerprint(key: bytes) -> str:
    """Eight hex digits that tell keys apart without showing them."""
    return hashlib.sha256(b"hexagcs key fingerprint" + key).hexdigest()[:8]


def new_link_id() -> int:
    """A random signing link id (0…255) for one connection."""
    return secrets.randbelow(256)


def write_new_key_file(path: str | os.PathLike) -> bytes:
    """Write a new random key as 64 hex digits to ``path`` (readable by its owner only).

    Raises
    ------
    FileFormatError
        When ``path`` exists or cannot be written.
    """
    key = secrets.token_bytes(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise FileFormatError(f"{path}: exists; not overwritten") from None
    except OSError as exc:
        raise FileFormatError(f"{path}: {exc.strerror or exc}") from exc
    with os.fdopen(fd, "w") as fh:
        fh.write(key.hex() + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    return key


@dataclass
class SigningState:
    """What we sign with and what the vehicle's heartbeats say about its signing.

    Attributes
    ----------
    key : bytes or None
        Our key; None when we do not sign.
    link_id : int
        Our signing link id.
    vehicle_signs : bool or None
        Whether the vehicle's last HEARTBEAT (or COMMAND_ACK) was signed (None before
        the first).
    vehicle_key_matches : bool or None
        Whether that signature verifies with our key (None when unsigned or we have none).
    """

    key: bytes | None = None
    link_id: int = 0
    vehicle_signs: bool | None = None
    vehicle_key_matches: bool | None = None

    def note_frame(self, frame: bytes | bytearray, signed: bool) -> int | None:
        """Record the signing of one frame of the vehicle (HEARTBEAT, COMMAND_ACK).

        Returns its timestamp when it is signed with our key (for our clock to follow).
        """
        self.vehicle_signs = signed
        if not signed or self.key is None:
            self.vehicle_key_matches = None
            return None
        self.vehicle_key_matches = signed_with(self.key, frame)
        return signature_timestamp(frame) if self.vehicle_key_matches else None

    def refusal(self) -> str | None:
        """Why the vehicle would ignore what we send, or None when signing is no reason.

        A vehicle that signs its own frames checks ours; it drops them when we do not
        sign or sign with another key.
        """
        if not self.vehicle_signs:
            return None
        if self.key is None:
            return (
                "the vehicle requires MAVLink signing and ignores unsigned commands "
                "(give its key with --signing-key-file KEY)"
            )
        if self.vehicle_key_matches is False:
            return (
                f"the vehicle signs with another key than ours ({fingerprint(self.key)}) "
                "and ignores what we sign"
            )
        return None

    def as_dict(self) -> dict[str, object]:
        """For ``hexagcs signing --json``."""
        return {
            "signing": self.key is not None,
            "key_fingerprint": fingerprint(self.key) if self.key is not None else None,
            "link_id": self.link_id if self.key is not None else None,
            "vehicle_signs": self.vehicle_signs,
            "vehicle_key_matches": self.vehicle_key_matches,
        }
