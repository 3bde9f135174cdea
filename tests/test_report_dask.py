"""`bbh report` on Dask: the stability section's cases as tasks on a LocalCluster of two workers
give the same tables as in this process, each piece records its host, and a second run takes
every piece from the cache."""
from __future__ import annotations

import json
import subprocess
import sys

TIMEOUT = 600


def _report(*args):
    return subprocess.run([sys.executable, "-m", "bbh.cli", "report", "--quick", "--sections", "stability",
                           "--no-progress", "--json", *map(str, args)], capture_output=True, text=True, timeout=TIMEOUT)


def _tables(out):
    results = json.loads((out / "results.json").read_text())
    section = results["sections"][0]
    return results, section, [b["rows"] for b in section["blocks"] if b["type"] == "table"]


def test_stability_pieces_on_two_workers_match_in_process_and_are_cached(tmp_path):
    here, there = tmp_path / "here", tmp_path / "there"
    r1 = _report("--out", here)
    r2 = _report("--out", there, "--workers", "2")
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr[-3000:] + r2.stderr[-3000:]
    res1, sec1, tables1 = _tables(here)
    res2, sec2, tables2 = _tables(there)
    assert sec1["status"] == sec2["status"] == "ok" and tables1 and tables1 == tables2
    assert res1["meta"]["engine"]["engine"] == "in-process" and res2["meta"]["engine"]["engine"] == "dask"
    cases = [c["name"] for c in sec2["data"]["results"]["cases"]]
    assert cases == [c["name"] for c in sec1["data"]["results"]["cases"]] and len(cases) > 1
    assert set(sec2["data"]["hosts"]) == set(cases) and all(sec2["data"]["hosts"].values())
    assert res2["meta"]["engine"]["executed"] == len(cases)
    r3 = _report("--out", there, "--workers", "2")
    assert r3.returncode == 0, r3.stderr[-3000:]
    res3, _, tables3 = _tables(there)
    assert res3["meta"]["engine"]["executed"] == 0 and res3["meta"]["engine"]["cached"] == len(cases)
    assert tables3 == tables2


def _read_scene_and_mesh(scene: str, mesh: str) -> tuple:
    """A piece function: what it sees of its inputs where it runs."""
    import os
    from pathlib import Path

    from bbh.data import mesh_dir

    return scene, Path(scene).read_bytes(), str(mesh_dir()), (mesh_dir() / mesh).read_bytes(), os.getpid()


def test_shipped_pieces_read_copies_of_their_files():
    """--ship-data: a piece's scene and the meshes reach it as bytes, unpacked into a scratch
    folder; the path argument and the mesh folder point at the copies while it runs."""
    import os

    from bbh.comparisons.report.pieces import Piece, call_piece, mesh_files, piece_bundle, scene_files
    from bbh.comparisons.report.settings import find_scene
    from bbh.data import mesh_dir

    scene = find_scene("bunny")
    files = scene_files(scene) + mesh_files("bunny")
    assert any(f.name == "bunny.ply" for f in files)
    p = Piece("bunny", _read_scene_and_mesh, {"scene": str(scene), "mesh": "bunny.ply"}, files=files,
              path_kwargs=("scene",), uses_mesh_dir=True)
    before = str(mesh_dir())
    got = call_piece(p.fn, p.kwargs, piece_bundle(p))
    path, text, meshes, ply, pid = got["result"]
    assert path != str(scene) and text == scene.read_bytes() and got["host"]
    assert meshes != before and ply == (mesh_dir() / "bunny.ply").read_bytes()
    assert str(mesh_dir()) == before and pid == os.getpid()  # restored after the piece
    assert not os.path.exists(path)  # the scratch copy is gone
