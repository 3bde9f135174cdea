"""Input files of tasks: a content hash (part of a cache key), the code's own fingerprint (so a
changed package redoes its tasks), and bundles that carry files to workers that do not see them
(`--ship-data`): a gzipped tar keeping the files' relative layout, with named places in it."""
from __future__ import annotations

import hashlib
import io
import os
import tarfile
from functools import lru_cache
from importlib import metadata
from pathlib import Path


def content_hash(files) -> str:
    """SHA-256 over the files' names (relative to the first one's folder) and bytes."""
    files = [Path(f) for f in files]
    h = hashlib.sha256()
    base = files[0].parent if files else Path(".")
    for f in files:
        h.update(os.path.relpath(f, base).encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The package version and a hash of its installed modules and compiled libraries: a cached
    task is reused only by the code that made it (an edited source checkout has another)."""
    import bbh

    try:
        version = metadata.version("mitsuba-bbh")
    except metadata.PackageNotFoundError:
        version = "unknown"
    roots = [Path(p) for p in bbh.__path__]
    files = sorted({f.resolve() for r in roots for pat in ("*.py", "*.so") for f in r.rglob(pat)
                    if "__pycache__" not in f.parts and "scenes" not in f.relative_to(r).parts[:1]})
    h = hashlib.sha256(version.encode())
    for f in files:
        h.update(str(f.name).encode())
        h.update(f.read_bytes())
    return f"{version}+{h.hexdigest()[:16]}"


def bundle(files, places) -> dict:
    """The files as a gzipped tar (paths relative to the folder holding them and every place),
    and each of `places` (paths: a scene, a search folder, the mesh folder) relative to it."""
    files = [Path(f).resolve() for f in files]
    places = [Path(p).resolve() for p in places]
    base = Path(os.path.commonpath([str(f.parent) for f in files] + [str(p) for p in places]))
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for f in files:
            tar.add(str(f), arcname=f.relative_to(base).as_posix(), recursive=False)
    return {"tar": buf.getvalue(), "places": [p.relative_to(base).as_posix() for p in places],
            "folders": [p.relative_to(base).as_posix() for p in places if p.is_dir()]}


def unpack(data: dict, folder) -> list[Path]:
    """Extracts a bundle into `folder`; returns where its places are there (folder places exist
    even when no file of the bundle is in them: a scene's <path> must name an existing folder)."""
    folder = Path(folder)
    with tarfile.open(fileobj=io.BytesIO(data["tar"]), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")
    for d in data.get("folders", []):
        (folder / d).mkdir(parents=True, exist_ok=True)
    return [folder / p for p in data["places"]]
