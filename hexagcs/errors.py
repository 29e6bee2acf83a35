"""Errors that the command line turns into one line and an exit code."""

from __future__ import annotations

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_NO_VEHICLE = 3
EXIT_REFUSED = 4
EXIT_FILE = 5
EXIT_SIGNING = 6
EXIT_INCOMPLETE = 7
EXIT_BUSY = 8
EXIT_SCHEDULER = 9
EXIT_NOT_VERIFIED = 10


class HexaError(Exception):
    """Base class: a message for the user and the process exit code."""

    exit_code = 1


class UsageError(HexaError):
    exit_code = EXIT_USAGE


class NoVehicleError(HexaError):
    """No heartbeat, or the link was lost, within the timeout."""

    exit_code = EXIT_NO_VEHICLE


class RefusedError(HexaError):
    """The vehicle refused a command or a parameter value."""

    exit_code = EXIT_REFUSED


class UnsupportedError(RefusedError, NotImplementedError):
    """What was asked needs something hexagcs does not know of this autopilot (its System
    ID parameters, its stick limits, its rate controller's parameter names)."""


class FileFormatError(HexaError):
    """A file could not be read or does not have the expected format."""

    exit_code = EXIT_FILE


class SigningError(RefusedError):
    """The vehicle ignores what we send: it requires MAVLink signing and we do not sign,
    or sign with another key."""

    exit_code = EXIT_SIGNING


class VehicleBusyError(HexaError):
    """The vehicle is armed where the command needs it on the ground; it was left alone."""

    exit_code = EXIT_BUSY


class SchedulerError(HexaError):
    """The Dask scheduler of ``--scheduler`` refused the connection, did not finish the
    handshake in time, or is no Dask scheduler."""

    exit_code = EXIT_SCHEDULER


class PartialUploadError(HexaError):
    """A gain upload to the vehicle was left half-done by a ground station that died: the
    vehicle flies a mix of old and new gains, and the message says how to restore them."""

    exit_code = EXIT_INCOMPLETE


class NotVerifiedError(HexaError):
    """A verification flight did not verify the gains on the vehicle: it aborted, lost the
    link, or a rate step measured no rise. After an upload the gains before it are put
    back first, and the message says whether that worked."""

    exit_code = EXIT_NOT_VERIFIED
