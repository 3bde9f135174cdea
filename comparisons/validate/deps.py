"""The files a scene reads: the scene, the files it <include>s, every file a `filename` parameter
names (meshes, textures, volumes), found as Mitsuba's resolver finds them (beside the file that
names it, beside the scene, in the scene's <path> folders, in the extra search folders), and its
render-test references. They key the cache (a changed mesh or reference redoes the scene) and
make the bundle (bbh.comparisons.engine.files) that `--ship-data` sends to workers that do not
see the same files.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

_VAR = re.compile(r"\$(\w+)")


def _values(root, defines: dict) -> dict:
    return {**{d.get("name"): d.get("value") for d in root.iter("default")}, **{k: str(v) for k, v in defines.items()}}


def scene_dependencies(scene, defines=None, search_paths=(), extra=()) -> list[Path]:
    """The existing files the scene (a path, or a bbh.mitsuba.scene_xml.SceneFile whose parsed
    files are reused) reads: the scene first, then sorted, `extra` ones included."""
    from bbh.mitsuba.scene_xml import SceneFile

    scene_file = SceneFile.of(scene, defines)
    scene = scene_file.path
    files = scene_file.includes
    try:
        root = scene_file.parse()
        values = _values(root, scene_file.defines)
        folders = [scene.parent / _VAR.sub(lambda m: values.get(m.group(1), m.group(0)), p.get("value", ""))
                   for p in root.iter("path")]
    except ET.ParseError:
        values, folders = dict(scene_file.defines), []
    folders += [Path(f) for f in search_paths]
    found = set()
    for f in files:
        try:
            root = scene_file.parse(f)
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


def path_folders(scene) -> list[Path]:
    """The existing folders the scene's <path> elements name (Mitsuba refuses a missing one);
    scene: a path or a bbh.mitsuba.scene_xml.SceneFile."""
    from bbh.mitsuba.scene_xml import SceneFile

    scene_file = SceneFile.of(scene)
    scene = scene_file.path
    try:
        root = scene_file.parse()
    except ET.ParseError:
        return []
    values = _values(root, {})
    out = [scene.parent / _VAR.sub(lambda m: values.get(m.group(1), m.group(0)), p.get("value", ""))
           for p in root.iter("path")]
    return [f for f in out if f.is_dir()]
