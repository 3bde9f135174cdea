"""The files a Mitsuba XML scene reads, found before Mitsuba loads it: every file name the XML
gives (meshes, textures, environment maps, spectra, measured BSDFs, included files: any
`filename` attribute and any <string> value), with $parameters filled in, resolved as
Mitsuba's file resolver will resolve them (the including file's folder, the scene's folder,
then the mesh folder and the project scenes' folder that bbh adds). `bbh render` refuses an
output that is one of them, so that a render never writes over its own inputs. The XML itself
is read by scene_xml.SceneFile.
"""
from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from ..data import mesh_dir, scene_dir

# A scene file's meshes/<file> that is not beside the scene is looked up in the mesh folder
# (bbh.data.mesh_dir: bbh --mesh-dir DIR or $BBH_MESH_DIR), any other in the project scenes.
MESH_PREFIX = "meshes"


def xml_defaults(root) -> dict:
    return {d.get("name"): d.get("value") for d in root.findall("default")}


def resolve_params(value: str, values: dict) -> str:
    """$name replaced by its value (a name without one is left as it is)."""
    return re.sub(r"\$(\w+)", lambda m: str(values.get(m.group(1), m.group(0))), value)


def file_candidates(scene_path: Path, rel: str, folders=()) -> list[Path]:
    """Where Mitsuba may find a file the scene names, in the order it looks: each of `folders`
    (an included file's own folder first), the scene's folder, then a meshes/... file in the
    mesh folder and any other in the project scenes' folder."""
    rel_path = Path(rel)
    if rel_path.is_absolute():
        return [rel_path]
    out = [Path(f) / rel_path for f in folders] + [Path(scene_path).parent / rel_path]
    if rel_path.parts[:1] == (MESH_PREFIX,):
        out.append(mesh_dir().joinpath(*rel_path.parts[1:]))
    else:
        out.append(scene_dir() / rel_path)
    return out


def find_scene_file(scene_path: Path, rel: str, folders=()) -> Path | None:
    """Where Mitsuba will find a file the scene names (also looking in `folders`: the scene's
    <path> entries, extra search paths); None if nowhere."""
    return next((c for c in file_candidates(scene_path, rel, folders) if c.is_file()), None)


def _label(el) -> str:
    return f"<{el.tag}" + (f" type=\"{el.get('type')}\"" if el.get("type") else "") + ">"


def _named_files(root, values: dict):
    """(where, file name) for every file name an XML element gives; `where` names the element
    and, for a <string>, the plugin it belongs to: '<emitter type="envmap"> <string name="filename">'."""
    parents = {child: parent for parent in root.iter() for child in parent}
    for el in root.iter():
        if el.get("filename") is not None:
            yield _label(el), resolve_params(el.get("filename"), values)
        if el.tag == "string" and el.get("value"):
            owner = parents.get(el)
            where = (f"{_label(owner)} " if owner is not None else "") + f"<string name=\"{el.get('name')}\">"
            yield where, resolve_params(el.get("value"), values)


def scene_inputs(scene) -> dict[str, str]:
    """realpath of each existing file the scene (a scene_xml.SceneFile, whose parsed files this
    reuses) reads -> what names it ('envmap.xml: <string name="filename">'); the scene file
    itself included. Included files are followed; a file that does not parse contributes itself
    only (loading it reports the error)."""
    scene_path = scene.path
    found: dict[str, str] = {}
    pending = [(scene_path, "the scene file itself")]
    while pending:
        path, why = pending.pop()
        real = os.path.realpath(path)
        if real in found:
            continue
        found[real] = why
        try:
            root = scene.parse(path)
        except (ET.ParseError, OSError, UnicodeError):
            continue
        local = {**xml_defaults(root), **scene.defines}
        folders = [path.parent] if path != scene_path else []
        for label, name in _named_files(root, local):
            if not name or "$" in name:
                continue
            for c in file_candidates(scene_path, name, folders):
                if c.is_file():
                    what = f"{path.name}: {label} value \"{name}\""
                    if c.suffix.lower() == ".xml" and label == "<include>":
                        pending.append((c, what))
                    else:
                        found.setdefault(os.path.realpath(c), what)
    return found


def read_by_scene(out: Path, inputs: dict[str, str]) -> str | None:
    """What in the scene names `out` (symlinks and hard links followed), or None."""
    real = os.path.realpath(out)
    if real in inputs:
        return inputs[real]
    if out.exists():
        for path, why in inputs.items():
            try:
                if os.path.samefile(out, path):
                    return why
            except OSError:
                continue
    return None
