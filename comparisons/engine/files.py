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


def _package_files() -> list[Path]:
    """The package's Python modules (bbh and bbh.comparisons, wherever an editable or a wheel
    install puts them; the scenes left out) and its compiled core and plugin."""
    import importlib.util

    import bbh
    import bbh.comparisons

    files = set()
    for pkg in (bbh, bbh.comparisons):
        root = Path(pkg.__file__).parent
        files.update(f.resolve() for f in root.rglob("*.py")
                     if "__pycache__" not in f.parts and f.relative_to(root).parts[0] != "scenes")
    core = importlib.util.find_spec("bbh._core")
    if core is not None and core.origin:
        files.add(Path(core.origin).resolve())
    from bbh.mitsuba.shape_plugin import plugin_file

    if plugin_file().is_file():
        files.add(plugin_file().resolve())
    return sorted(files)


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The package version and a hash of its modules and compiled libraries: a cached task is
    reused only by the code that made it (an edited source checkout has another fingerprint)."""
    try:
        version = metadata.version("mitsuba-bbh")
    except metadata.PackageNotFoundError:
        version = "unknown"
    h = hashlib.sha256(version.encode())
    for f in _package_files():
        h.update(f.name.encode() + b"\0" + f.read_bytes())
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
