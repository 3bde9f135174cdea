"""The mark bbh leaves in the images it writes (a "Software" string attribute in an EXR header,
a "Software" tEXt chunk in a PNG), read back from the file's header without an image library:
a later render replaces an existing image only when it carries the mark, so that a photo.png
of the user's beside the photo.exr asked for is never silently overwritten."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

MARK_KEY = "Software"
MARK_VALUE = "bbh render"

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_EXR_MAGIC = b"\x76\x2f\x31\x01"
_HEADER_LIMIT = 1 << 20  # bytes read of a header at most


def png_text(path) -> dict[str, str]:
    """The tEXt, zTXt and iTXt entries of a PNG before its image data ({} if it is not a PNG)."""
    out = {}
    with open(path, "rb") as fh:
        if fh.read(8) != _PNG_SIGNATURE:
            return out
        read = 8
        while read < _HEADER_LIMIT:
            head = fh.read(8)
            if len(head) < 8:
                break
            length, kind = struct.unpack(">I4s", head)
            if kind == b"IDAT" or kind == b"IEND" or length > _HEADER_LIMIT:
                break
            data = fh.read(length)
            fh.read(4)  # CRC
            read += 12 + length
            key, _, rest = data.partition(b"\0")
            try:
                if kind == b"tEXt":
                    out[key.decode("latin-1")] = rest.decode("latin-1")
                elif kind == b"zTXt" and rest[:1] == b"\0":
                    out[key.decode("latin-1")] = zlib.decompress(rest[1:]).decode("latin-1")
                elif kind == b"iTXt" and rest[:2] == b"\0\0":  # uncompressed
                    _lang, _, rest = rest[2:].partition(b"\0")
                    _translated, _, text = rest.partition(b"\0")
                    out[key.decode("latin-1")] = text.decode("utf-8", "replace")
            except (zlib.error, UnicodeError):
                continue
    return out


def exr_strings(path) -> dict[str, str]:
    """The string attributes of an EXR's (first) header ({} if it is not an EXR)."""
    out = {}
    with open(path, "rb") as fh:
        data = fh.read(_HEADER_LIMIT)
    if data[:4] != _EXR_MAGIC:
        return out
    pos = 8  # magic, version and flags
    while pos < len(data):
        end = data.find(b"\0", pos)
        if end < 0 or end == pos:  # the empty name ends the header
            break
        name = data[pos:end]
        tend = data.find(b"\0", end + 1)
        if tend < 0 or tend + 5 > len(data):
            break
        kind = data[end + 1:tend]
        (size,) = struct.unpack("<i", data[tend + 1:tend + 5])
        value = data[tend + 5:tend + 5 + size]
        if size < 0 or len(value) < size:
            break
        if kind == b"string":
            out[name.decode("latin-1")] = value.decode("utf-8", "replace")
        pos = tend + 5 + size
    return out


def written_by_bbh(path) -> bool:
    """Whether the EXR or PNG at path carries bbh's mark (False for anything unreadable)."""
    path = Path(path)
    try:
        strings = png_text(path) if path.suffix.lower() == ".png" else exr_strings(path)
    except OSError:
        return False
    return strings.get(MARK_KEY, "").startswith(MARK_VALUE)
