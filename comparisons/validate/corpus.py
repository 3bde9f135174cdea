"""Which files of the paths given to `bbh validate` are scenes to render.

A file named on the command line is a scene (it must be XML with a <scene> root). A folder is
searched recursively for *.xml; of those, fragments are skipped with the reason: files whose root
element is not <scene>, files that do not parse, and files that another scene of the search
<include>s (Mitsuba's test scenes keep shared geometry in such files, whose root is <scene> too).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

SCENE_SUFFIX = ".xml"


@dataclass
class Corpus:
    scenes: list = field(default_factory=list)     # [(path, display name)], in a fixed order
    skipped: list = field(default_factory=list)    # [(path, reason)]
    # path -> its bbh.mitsuba.scene_xml.SceneFile, as read here (run.plan reads the scenes on)
    files: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return {"scenes": [name for _, name in self.scenes],
                "skipped": [{"file": str(p), "reason": r} for p, r in self.skipped]}


def _root_tag(scene) -> tuple[str | None, str | None]:
    """(root tag, None) or (None, why the file is not XML), of a SceneFile's file."""
    try:
        return scene.parse().tag, None
    except ET.ParseError as e:
        return None, f"not XML ({e})"
    except OSError as e:
        return None, f"unreadable ({e.strerror or e})"


def _included_by(scenes: list) -> dict[Path, Path]:
    """file -> a scene (of the SceneFiles given) that <include>s it (directly or through another include)."""
    out = {}
    for s in scenes:
        for f in s.includes[1:]:
            out.setdefault(f.resolve(), s.path)
    return out


def find_scenes(paths) -> Corpus:
    """The scenes among `paths` (files and folders); raises FileNotFoundError / ValueError for a
    path that does not exist or a named file that is not a scene, and ValueError when nothing
    is left to render."""
    from bbh.mitsuba.scene_xml import SceneFile, XmlFiles

    if not paths:
        raise ValueError("no scene file or folder given")
    corpus = Corpus()
    xml = XmlFiles()  # a fragment several scenes include is parsed once

    def read(f: Path):
        return corpus.files.setdefault(f, SceneFile(f, xml=xml))

    seen: set[Path] = set()
    searched: list[tuple[Path, str]] = []  # candidates from folders: (path, display name)
    for given in map(Path, paths):
        if not given.exists():
            raise FileNotFoundError(f"{given}: no such file or folder")
        if given.is_file():
            tag, why = _root_tag(read(given))
            if why is not None:
                raise ValueError(f"{given}: {why}")
            if tag != "scene":
                raise ValueError(f"{given}: the XML root element is <{tag}>, a Mitsuba scene file needs <scene>")
            if given.resolve() not in seen:
                seen.add(given.resolve())
                corpus.scenes.append((given, f"{given.parent.name}/{given.name}" if given.parent.name else given.name))
            continue
        for f in sorted(given.rglob(f"*{SCENE_SUFFIX}")):
            if f.is_file() and not any(part.startswith(".") for part in f.relative_to(given).parts):
                rel = f.relative_to(given)
                # A scene right inside the folder keeps the folder's name (a group's name says what it tests).
                searched.append((f, rel.as_posix() if len(rel.parts) > 1 else f"{given.resolve().name}/{rel}"))
    candidates = []
    for f, name in searched:
        if f.resolve() in seen:
            continue
        seen.add(f.resolve())
        tag, why = _root_tag(read(f))
        if why is not None:
            corpus.skipped.append((f, why))
        elif tag != "scene":
            corpus.skipped.append((f, f"a fragment: root element <{tag}>, not <scene>"))
        else:
            candidates.append((f, name))
    includers = _included_by([read(f) for f, _ in candidates] + [read(f) for f, _ in corpus.scenes])
    for f, name in candidates:
        by = includers.get(f.resolve())
        if by is not None:
            corpus.skipped.append((f, f"a fragment: included by {by}"))
        else:
            corpus.scenes.append((f, name))
    names = [n for _, n in corpus.scenes]
    corpus.scenes = [(f, n if names.count(n) == 1 else str(f)) for f, n in corpus.scenes]  # names are keys
    if not corpus.scenes:
        raise ValueError(f"no scene to render in {', '.join(map(str, paths))}"
                         + (f" ({len(corpus.skipped)} fragment(s) skipped)" if corpus.skipped else ""))
    return corpus
