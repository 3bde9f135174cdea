"""Meshes: loading from files (trimesh), the generated icosahedron, and the article's three."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .data import MESH_DIR_ENV, mesh_dir, missing_mesh_message
from .mesh_files import check_mesh_file

__all__ = ["ARTICLE_MESHES", "MESH_DIR_ENV", "mesh_dir", "load_mesh", "icosahedron", "named_mesh",
           "bounding_sphere"]

# name -> (file in the mesh folder, label in the article's tables); None file: generated.
ARTICLE_MESHES = {
    "bunny": ("bunny.ply", "Bunny"),
    "suzanne": ("suzanne.obj", "Monkey"),
    "ico": (None, "Ico"),
}


def load_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Loads a triangle mesh with trimesh: (vertices float32 (N,3), faces int32 (M,3)).

    Vertices are kept as stored (no merging or reordering), polygons are triangulated.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    check_mesh_file(path)  # binary .obj, PLY without faces: trimesh's errors would not say so
    source, kind = str(path), None
    if path.suffix.lower() == ".obj":
        data = path.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            # Latin-1 comments or names: trimesh would ask charset_normalizer to guess the
            # encoding; OBJ's syntax is ASCII, so reading the bytes as Latin-1 keeps it intact.
            source, kind = io.BytesIO(data.decode("latin-1").encode("utf-8")), "obj"
    try:
        mesh = trimesh.load(source, file_type=kind, force="mesh", process=False)
    except ImportError as e:  # an optional module trimesh wants for this file (e.g. to guess a text encoding)
        raise ValueError(f"{path}: cannot read the mesh: trimesh needs the module {e.name or e} for this "
                         "file") from e
    except (IndexError, KeyError, ValueError, TypeError, UnicodeDecodeError) as e:
        # trimesh's own errors (a face index past the vertex list, a malformed header) do not
        # name the file.
        raise ValueError(f"{path}: cannot read the mesh ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path}: no triangles found")
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float32)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: a face refers to vertex {int(f.max()) if f.max() >= len(v) else int(f.min())}, "
                         f"outside the file's {len(v)} vertices")
    return v, f


def icosahedron(radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The regular icosahedron (12 vertices, 20 triangles, outward winding), circumradius `radius`."""
    phi = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, phi, 0], [1, phi, 0], [-1, -phi, 0], [1, -phi, 0],
                  [0, -1, phi], [0, 1, phi], [0, -1, -phi], [0, 1, -phi],
                  [phi, 0, -1], [phi, 0, 1], [-phi, 0, -1], [-phi, 0, 1]], dtype=np.float64)
    v *= radius / np.linalg.norm(v[0])
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int32)
    return v.astype(np.float32), f


def named_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    """One of the article's meshes by name: 'bunny', 'suzanne' (the article's Monkey) or 'ico'."""
    if name not in ARTICLE_MESHES:
        raise ValueError(f"unknown mesh '{name}' (expected one of {', '.join(ARTICLE_MESHES)})")
    filename, _ = ARTICLE_MESHES[name]
    if filename is None:
        return icosahedron()
    path = mesh_dir() / filename
    if not path.is_file():
        raise FileNotFoundError(missing_mesh_message(filename))
    return load_mesh(path)


def bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of the bounding box and the largest distance from it to a vertex."""
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) == 0:
        return np.zeros(3), 1.0
    center = 0.5 * (v.min(axis=0) + v.max(axis=0))
    return center, float(np.sqrt(((v - center) ** 2).sum(axis=1).max()))
