"""Checks of a mesh file before a loader reads it, where the loaders' own errors hide the cause:
Mitsuba's PLY loader on a file without faces fails in a Dr.Jit kernel ("operands have
incompatible sizes"), its OBJ loader on binary data talks of normals, and trimesh on a binary
.obj asks for the charset_normalizer module. Each check raises ValueError naming the file."""
from __future__ import annotations

from pathlib import Path

_TEXT_SAMPLE = 1 << 16     # bytes of an .obj looked at for binary data
_HEADER_LIMIT = 1 << 16    # a PLY header longer than this is not one
_CHUNK = 1 << 22


def check_ply(path: Path) -> None:
    """A PLY file: the 'ply' magic and a header that declares at least one face."""
    with open(path, "rb") as fh:
        head = fh.read(_HEADER_LIMIT)
    if not (head.startswith(b"ply\n") or head.startswith(b"ply\r") or head.rstrip(b"\r\n") == b"ply"):
        raise ValueError(f"{path}: invalid PLY header (the file does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise ValueError(f"{path}: invalid PLY header (no end_header in its first {_HEADER_LIMIT} bytes)")
    counts = {}
    for line in head[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == "element":
            try:
                counts[words[1]] = int(words[2])
            except ValueError:
                raise ValueError(f"{path}: invalid PLY header line '{line.strip()}'") from None
    if counts.get("face", 0) <= 0:
        raise ValueError(f"{path}: the PLY file has {counts.get('vertex', 0)} vertices but no faces "
                         "(a mesh needs triangles)")


def _looks_binary(sample: bytes) -> bool:
    """NUL bytes, or more than 1 % control bytes other than tab, newlines and form feed."""
    if b"\0" in sample:
        return True
    controls = sum(1 for b in sample if b < 32 and b not in (9, 10, 12, 13))
    return controls > 0.01 * max(len(sample), 1)


def check_obj(path: Path) -> None:
    """A Wavefront .obj: text (not binary data) with at least one face line."""
    with open(path, "rb") as fh:
        sample = fh.read(_TEXT_SAMPLE)
        if _looks_binary(sample):
            raise ValueError(f"{path}: not a text OBJ file (it holds binary data); Wavefront .obj files are text")
        data, tail = sample, b""
        while True:
            lines = (tail + data).split(b"\n")
            tail = lines.pop()
            if any(l.lstrip().startswith(b"f ") or l.lstrip().startswith(b"f\t") for l in lines):
                return
            data = fh.read(_CHUNK)
            if not data:
                break
    if tail.lstrip().startswith((b"f ", b"f\t")):
        return
    raise ValueError(f"{path}: the OBJ file has no faces ('f' lines): a mesh needs triangles")


def check_mesh_file(path) -> None:
    """check_ply or check_obj by the file's suffix; other formats are left to their loader."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        check_ply(path)
    elif suffix == ".obj":
        check_obj(path)
