"""A report section as independent pieces (per mesh, per scene, per stability case), the unit of
work that bbh.comparisons.engine runs in this process or as Dask tasks.

A section module has `pieces(ctx) -> [Piece]` (cheap: it only says what to run) and
`assemble(ctx, results) -> section` (tables and figures from the pieces' results, on the machine
that writes the report). `results` maps each piece's name to its result, or to a `Failed` with
the reason. A piece's function is a module-level one taking plain arguments, so it pickles by
reference; its result says which host computed it (`call_piece`), and a section never puts
timings of two hosts in one ratio: each ratio it shows is made inside one piece.
"""
from __future__ import annotations

import os
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable


@dataclass
class Piece:
    name: str                       # unique within its section
    fn: Callable
    kwargs: dict
    files: list = field(default_factory=list)     # input files (their content keys the cache)
    path_kwargs: tuple = ()         # kwargs holding paths of `files` (rewritten with --ship-data)
    uses_mesh_dir: bool = False     # reads named meshes from bbh.data.mesh_dir()


@dataclass
class Failed:
    reason: str


def call_piece(fn, kwargs: dict, data: dict | None = None) -> dict:
    """Runs one piece (on a worker or here): {'host', 'seconds', 'result'}. With `data` (a bundle
    of the piece's files) the files are unpacked into a scratch folder first, the path arguments
    pointed at the copies and the mesh folder at the shipped meshes."""
    from bbh.data import MESH_DIR_ENV

    start = time.perf_counter()
    if data is None:
        result = fn(**kwargs)
    else:
        from ..engine.files import unpack

        saved = os.environ.get(MESH_DIR_ENV)
        with tempfile.TemporaryDirectory(prefix="bbh-report-") as tmp:
            places = unpack(data, tmp)
            kw = dict(kwargs)
            for name, place in zip(data["path_kwargs"], places):
                kw[name] = str(place)
            if data.get("mesh_dir"):
                os.environ[MESH_DIR_ENV] = str(places[-1])
            try:
                result = fn(**kw)
            finally:
                if data.get("mesh_dir"):
                    if saved is None:
                        os.environ.pop(MESH_DIR_ENV, None)
                    else:
                        os.environ[MESH_DIR_ENV] = saved
    return {"host": socket.gethostname(), "seconds": time.perf_counter() - start, "result": result}


def piece_bundle(piece: Piece) -> dict | None:
    """The piece's files as a bundle for workers that do not see them (None: it reads none)."""
    from bbh.data import mesh_dir

    from ..engine.files import bundle

    places = [Path(piece.kwargs[k]) for k in piece.path_kwargs]
    if piece.uses_mesh_dir:
        places.append(mesh_dir())
    if not piece.files and not places:
        return None
    data = bundle(piece.files, places)
    data["path_kwargs"] = list(piece.path_kwargs)
    data["mesh_dir"] = piece.uses_mesh_dir
    return data


def run_section(mod, ctx) -> dict:
    """A section's pieces run here, one after another, and assembled (what `mod.run(ctx)` does)."""
    results = {}
    for p in mod.pieces(ctx):
        try:
            results[p.name] = call_piece(p.fn, p.kwargs)
        except Exception as e:  # noqa: BLE001 - a piece's failure is reported by its section
            results[p.name] = Failed(f"{type(e).__name__}: {e}")
    return mod.assemble(ctx, results)


def ok(results: dict) -> dict:
    """The pieces that finished: name -> result."""
    return {k: v["result"] for k, v in results.items() if not isinstance(v, Failed)}


def hosts(results: dict) -> dict:
    """name -> host of each finished piece."""
    return {k: v["host"] for k, v in results.items() if not isinstance(v, Failed)}


def failures(results: dict) -> dict:
    return {k: v.reason for k, v in results.items() if isinstance(v, Failed)}


def mesh_files(mesh: str) -> list[Path]:
    """The file a named mesh is read from (none for a generated one)."""
    from bbh.data import mesh_dir
    from bbh.meshes import ARTICLE_MESHES

    filename = ARTICLE_MESHES[mesh][0]
    return [] if filename is None or not (mesh_dir() / filename).is_file() else [mesh_dir() / filename]


def scene_files(scene) -> list[Path]:
    """The files a project scene reads (the scene, its includes, meshes and textures)."""
    from bbh.data import mesh_dir

    from ..validate.deps import scene_dependencies

    return scene_dependencies(scene, search_paths=[mesh_dir().parent])
