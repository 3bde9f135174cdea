"""The files a scene reads: the scene, the files it <include>s, every file a `filename` parameter
names (meshes, textures, volumes), found as Mitsuba's resolver finds them (beside the file that
names it, beside the scene, in the scene's <path> folders, in the extra search folders), and its
render-test references. They key the cache (a changed mesh or reference redoes the scene) and
make the bundle that `--ship-data` sends to workers that do not see the same files.
"""
from __future__ import annotations

import hashlib
import io
import os
import re
import tarfile
import xml.etree.ElementTree as ET
from pathlib import Path

_VAR = re.compile(r"\$(\w+)")


def _values(root, defines: dict) -> dict:
    return {**{d.get("name"): d.get("value") for d in root.iter("default")}, **{k: str(v) for k, v in defines.items()}}


def scene_dependencies(scene, defines=None, search_paths=(), extra=()) -> list[Path]:
    """The existing files the scene reads (the scene first, then sorted), `extra` ones included."""
    from bbh.mitsuba.render import included_files

    scene = Path(scene)
    files = included_files(scene)
    try:
        values = _values(ET.parse(scene).getroot(), defines or {})
        folders = [scene.parent / _VAR.sub(lambda m: values.get(m.group(1), m.group(0)), p.get("value", ""))
                   for p in ET.parse(scene).getroot().iter("path")]
    except ET.ParseError:
        values, folders = dict(defines or {}), []
    folders += [Path(f) for f in search_paths]
    found = set()
    for f in files:
        try:
            root = ET.parse(f).getroot()
        except ET.ParseError:
            continue
        for node in root.iter("string"):
            if node.get("name") != "filename":
                continue
            rel = _VAR.sub(lambda m: values.get(m.group(1), m.group(0)), node.get("value", ""))
            for base in [f.parent, scene.parent, *folders]:
                c = base / rel
                if c.is_file():
                    found.add(c)
                    break
    found.update(Path(e) for e in extra if Path(e).is_file())
    found.difference_update(files)
    return files + sorted(found, key=lambda p: str(p))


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


def bundle(files, scene, search_paths=()) -> dict:
    """A gzipped tar of the files with their relative layout kept (paths relative to the folder
    that holds them all), and where the scene and the search folders sit inside it."""
    files = [Path(f).resolve() for f in files]
    places = [Path(scene).resolve(), *[Path(p).resolve() for p in search_paths]]
    base = Path(os.path.commonpath([str(f.parent) for f in files] + [str(p) for p in places]))
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for f in files:
            tar.add(str(f), arcname=f.relative_to(base).as_posix(), recursive=False)
    return {"tar": buf.getvalue(), "scene": places[0].relative_to(base).as_posix(),
            "search_paths": [p.relative_to(base).as_posix() for p in places[1:]]}


def unpack(data: dict, folder) -> tuple[Path, list[Path]]:
    """Extracts a bundle into `folder`; returns the scene's path there and the search folders."""
    folder = Path(folder)
    with tarfile.open(fileobj=io.BytesIO(data["tar"]), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")
    return folder / data["scene"], [folder / p for p in data["search_paths"]]
