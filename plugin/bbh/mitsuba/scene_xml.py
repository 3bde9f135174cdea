"""A Mitsuba XML scene file read once: `SceneFile`.

It holds the path, the caller's $name values (-D) and every XML file the checks before Mitsuba's
own parser read (the scene and the files it <include>s), each parsed at most once, and what is
read from them: the root, the values of $names, the top-level integrator's type and parameters,
the bbh_* accel settings it sets, the included files, which $names the scene uses, the files it
names (scene_files.scene_inputs). The routes of render_file, `bbh render`'s output checks,
`bbh diff` and `bbh validate` share one object per scene.

Nothing is read when the object is made: each fact is read when first asked for, so that errors
come in the order the callers check (a bad path before bad XML, a bad output before either).
"""
from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from ..names import INTEGRATORS as BBH_INTEGRATORS
from ..params import parse_bool
from .scene_files import resolve_params, scene_inputs, xml_defaults

# Mitsuba's <integer>/<float>/<boolean>/<string> elements and how to read their values.
_PARAM_TAGS = {"integer": int, "float": float, "boolean": None, "string": str}
# Parameters of a Mitsuba integrator that mean the same for its twin.
_TWIN_PARAMS = {"max_depth", "rr_depth", "hide_emitters", "emitter_samples", "bsdf_samples", "shading_samples"}
# Parameters of a bbh_* integrator in the scene that choose the accel; the scene's own values
# are used unless the caller sets them (render_file's accel/traversal/builder/robust).
BBH_ACCEL_PARAMS = ("accel", "traversal", "builder", "robust")


def parse_xml(path) -> ET.Element:
    """The root of an XML file: the one place the scene checks parse XML (tests count the calls)."""
    return ET.parse(path).getroot()


class XmlFiles:
    """Parsed XML files (by real path) and file texts, each read at most once; a file that does
    not parse raises its error again each time it is asked for."""

    def __init__(self):
        self._roots: dict = {}
        self._texts: dict = {}

    def root(self, path) -> ET.Element:
        key = os.path.realpath(path)
        if key not in self._roots:
            try:
                self._roots[key] = parse_xml(path)
            except Exception as e:  # noqa: BLE001 - kept, and raised to every caller
                self._roots[key] = e
        found = self._roots[key]
        if isinstance(found, Exception):
            raise found.with_traceback(None)
        return found

    def text(self, path) -> str:
        key = os.path.realpath(path)
        if key not in self._texts:
            self._texts[key] = Path(path).read_text(errors="replace")
        return self._texts[key]


def _read_param(tag: str, name: str, text: str, itype: str):
    where = f"integrator {itype}: parameter"
    if tag == "boolean" or (tag == "string" and name == "robust"):
        return parse_bool(text, name, where)
    try:
        return _PARAM_TAGS[tag](text)
    except ValueError:
        raise ValueError(f"{where} {name}={text!r}: expected an {tag}") from None


@dataclass(eq=False)
class SceneFile:
    path: Path
    defines: dict = field(default_factory=dict)  # the caller's $name values (as strings)
    xml: XmlFiles = field(default_factory=XmlFiles, repr=False)  # shared by with_defines' copies

    def __post_init__(self):
        self.path = Path(self.path)
        self.defines = {k: str(v) for k, v in (self.defines or {}).items()}

    @classmethod
    def of(cls, scene, defines=None) -> SceneFile:
        """scene as a SceneFile: a path is wrapped; a SceneFile is kept, or with `defines` (not
        None) copied with them, its parsed files reused."""
        if isinstance(scene, SceneFile):
            return scene if defines is None else scene.with_defines(defines)
        return cls(scene, defines)

    def with_defines(self, defines) -> SceneFile:
        """The same file with other $name values; the files already read are not read again."""
        return SceneFile(self.path, defines, self.xml)

    def check_exists(self) -> None:
        """FileNotFoundError / ValueError unless the path is a file."""
        if self.path.is_dir():
            raise ValueError(f"{self.path} is a directory, not a scene file")
        if not self.path.is_file():
            raise FileNotFoundError(f"scene file not found: {self.path}")

    def parse(self, path=None) -> ET.Element:
        """The XML root of the scene file, or of another file it reads, parsed once (the parse
        error raised as it is: callers that skip files which do not parse catch it)."""
        return self.xml.root(self.path if path is None else path)

    @cached_property
    def root(self) -> ET.Element:
        """The scene file's <scene>, with clear errors for what is not a Mitsuba scene."""
        try:
            root = self.parse()
        except ET.ParseError as e:
            raise ValueError(f"{self.path}: not a Mitsuba XML scene (XML error: {e})") from None
        if root.tag != "scene":
            raise ValueError(f"{self.path}: the XML root element is <{root.tag}>, a Mitsuba scene file needs <scene>")
        return root

    @cached_property
    def values(self) -> dict:
        """$name -> value: the scene's <default>s, overridden by the caller's defines."""
        return {**xml_defaults(self.root), **self.defines}

    def _integrator(self, wanted) -> tuple[str | None, dict]:
        node = self.root.find("integrator")
        if node is None:
            return None, {}
        itype = resolve_params(node.get("type", ""), self.values)
        params = {}
        for child in node:
            if child.tag in _PARAM_TAGS and child.get("name") in wanted:
                name = child.get("name")
                try:
                    params[name] = _read_param(child.tag, name, resolve_params(child.get("value", ""), self.values),
                                               itype)
                except ValueError as e:
                    raise ValueError(f"{self.path}: {e}") from None
        return itype, params

    @cached_property
    def integrator(self) -> tuple[str | None, dict]:
        """The top-level <integrator>: its type and the plain parameters a twin shares
        (_TWIN_PARAMS), $names resolved; (None, {}) without one."""
        return self._integrator(_TWIN_PARAMS)

    @cached_property
    def integrator_accel_params(self) -> tuple[str | None, dict]:
        """The top-level <integrator>'s type and the bbh_* accel settings (BBH_ACCEL_PARAMS) it sets."""
        return self._integrator(set(BBH_ACCEL_PARAMS))

    def accel_settings(self, defaults: dict, **given) -> dict:
        """accel/traversal/builder/robust: the caller's value where it is not None, else the
        scene's own bbh_* integrator parameter, else `defaults`."""
        own_type, own = self.integrator_accel_params
        scene = own if own_type in BBH_INTEGRATORS else {}
        return {k: given.get(k) if given.get(k) is not None else scene.get(k, defaults[k]) for k in BBH_ACCEL_PARAMS}

    def carried_params(self, name: str) -> dict:
        """The scene's own integrator settings that mean the same for another integrator `name`."""
        own = self.integrator[1]
        if name in ("bbh_depth", "bbh_aov", "bbh_cost", "depth", "aov"):
            return {}
        if name in ("bbh_direct", "direct"):
            return {k: v for k, v in own.items() if k in ("emitter_samples", "bsdf_samples", "shading_samples",
                                                          "hide_emitters")}
        return {k: v for k, v in own.items() if k in ("max_depth", "rr_depth", "hide_emitters")}

    @cached_property
    def includes(self) -> list[Path]:
        """The scene file and every file it <include>s, recursively (each resolved beside the
        file that names it, else beside the scene, as Mitsuba's parser finds them; missing ones
        and ones that do not parse contribute nothing more: Mitsuba names them)."""
        out, todo = [], [self.path]
        while todo:
            f = todo.pop(0)
            if f in out or not f.is_file():
                continue
            out.append(f)
            try:
                root = self.parse(f)
            except ET.ParseError:
                continue
            for inc in root.iter("include"):
                name = inc.get("filename", "")
                for base in (f.parent, self.path.parent):
                    if (base / name).is_file():
                        todo.append(base / name)
                        break
        return out

    def uses_define(self, name: str) -> bool:
        """Whether the scene, or a file it includes, reads $name."""
        pattern = re.compile(r"\$" + re.escape(name) + r"\b")
        return any(pattern.search(self.xml.text(f)) for f in self.includes)

    @cached_property
    def inputs(self) -> dict[str, str]:
        """realpath of each existing file the scene reads -> what names it (scene_files.scene_inputs)."""
        return scene_inputs(self)
