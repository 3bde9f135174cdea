"""File names as Mitsuba takes them. Its functions take UTF-8 strings: a path whose bytes are
not UTF-8 (Python keeps such bytes as surrogate escapes) fails inside Mitsuba with nanobind's
"incompatible function arguments", and for an output only after the render. Checked first."""
from __future__ import annotations

import os
from pathlib import Path


def shown(path) -> str:
    """The path for a message: bytes that are not UTF-8 as \\x escapes."""
    return os.fsencode(os.fspath(path)).decode("utf-8", "backslashreplace")


def check_utf8_path(path, what: str) -> Path:
    """path as a Path, or ValueError naming `what` when its name is not valid UTF-8."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{what} {shown(path)}: the file name is not valid UTF-8, which Mitsuba needs; rename "
                         "it (or pick another folder)") from None
    return Path(path)
