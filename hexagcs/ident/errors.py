"""Errors raised by the identification library."""

from __future__ import annotations

from hexagcs.errors import FileFormatError


class IdentError(FileFormatError):
    """The data or a model cannot be used for identification (exit code 5).

    Raised with a one-line message for too little data, NaN or inf samples, non-uniform or
    mismatched sample rates, an input without excitation in the band of interest, a file
    that does not have the expected layout, or a model that has no continuous equivalent.
    """
