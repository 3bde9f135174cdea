"""bbh.BBH: the Python face of the C++ core (build on construction, trace batches of rays)."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from . import _core
from .validation import as_mesh_arrays

TRAVERSALS = {"baseline": 0, "cutoff": 1, "dirheur": 2, "ordered": 3, "wide": 4, "wide8": 5}
BUILDERS = ("median", "sah")
# median 1: the article's baseline counts (bench --table). sah: leaves of up to 8 and a node
# visit priced at 4 triangle tests, because the wide traversal tests four triangles in one SIMD
# step; the fastest of leaf sizes 2-16 x costs 0.5-8 on all three meshes (README, issue 7).
DEFAULT_LEAF_SIZE = {"median": 1, "sah": 8}
DEFAULT_SAH_TRAVERSAL_COST = 4.0
# What scenes (the Mitsuba plugin, its CLI and experiments) use unless told otherwise: the
# fastest configuration measured by `bbh bench --throughput`, not the article's.
SCENE_BUILDER = "sah"
SCENE_TRAVERSAL = "wide8"


@dataclass
class Hits:
    """Per-ray results: t (inf on a miss), prim (-1 on a miss), barycentrics u, v
    (p = (1-u-v) p0 + u p1 + v p2), and with counters the per-ray box and triangle tests."""
    t: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    box_tests: np.ndarray | None = None
    tri_tests: np.ndarray | None = None
    totals: dict = field(default_factory=dict)

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0

    def __len__(self) -> int:
        return len(self.t)


def traversal_id(name: str) -> int:
    try:
        return TRAVERSALS[name]
    except KeyError:
        raise ValueError(f"unknown traversal '{name}' (expected one of {', '.join(TRAVERSALS)})") from None


def _components(a, name: str):
    """Three 1-D float32 views (x, y, z) of a ray array without copying where possible.

    Accepts NumPy-like (N, 3) arrays and Dr.Jit 3-vectors (Array3f / Point3f / Vector3f,
    whose x, y, z are separate buffers exported through DLPack).
    """
    if _is_drjit_vector(a):
        return tuple(_drjit_component(c) for c in (a.x, a.y, a.z))
    arr = np.asarray(a)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if arr.dtype != np.float32:
        if not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(f"{name} must be floating point, got dtype {arr.dtype}")
        arr = arr.astype(np.float32)
    return arr[:, 0], arr[:, 1], arr[:, 2]


def _ray_components(origins, directions):
    """Origin and direction components with a common length; Dr.Jit literals (size 1, e.g. a
    pinhole camera's origin) are broadcast with stride 0, not copied."""
    o = _components(origins, "origins")
    d = _components(directions, "directions")
    n = max(len(c) for c in o + d)
    comps = []
    for name, group in (("origins", o), ("directions", d)):
        for c in group:
            if len(c) == 1 and n != 1:
                c = np.broadcast_to(c, (n,))
            elif len(c) != n:
                raise ValueError(f"{name} has {len(c)} rays but the other ray array has {n}")
            comps.append(c)
    return tuple(comps[:3]), tuple(comps[3:]), n


def _is_drjit(a) -> bool:
    """Dr.Jit arrays, including Mitsuba's aliases (mitsuba.Point3f is a Dr.Jit type)."""
    dr = sys.modules.get("drjit")
    return dr is not None and dr.is_array_v(a)


def _is_drjit_vector(a) -> bool:
    if not _is_drjit(a):
        return False
    import drjit as dr

    return dr.size_v(a) == 3 and dr.depth_v(a) == 2


def _on_cuda_device(a) -> bool:
    """True for arrays that live on a CUDA device (DLPack device type 2 = kDLCUDA, 13 = managed)."""
    if _is_drjit_vector(a):
        a = a.x
    dev = getattr(a, "__dlpack_device__", None)
    if dev is None or isinstance(a, np.ndarray):
        return False
    try:
        return dev()[0] in (2, 13)
    except Exception:
        return False


def _drjit_component(c):
    import drjit as dr

    dr.eval(c)
    if dr.type_v(c) != dr.VarType.Float32 or dr.depth_v(c) != 1:
        raise ValueError(f"Dr.Jit ray components must be float32, got {type(c).__name__}")
    return np.from_dlpack(c)


def _scalar_or_array(x, n: int, name: str):
    if x is None:
        return None
    if np.isscalar(x):
        return float(x)
    if _is_drjit(x):
        arr = _drjit_component(x)
    else:
        arr = np.asarray(x, dtype=np.float32)
    if arr.shape == (1,) and n != 1:
        return float(arr[0])  # a Dr.Jit literal broadcast over all rays
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return arr


def _range_args(tmin, tmax, n: int) -> tuple:
    """The core's (tmin array | None, tmax array | None, tmin scalar, tmax scalar) arguments."""
    lo, hi = _scalar_or_array(tmin, n, "tmin"), _scalar_or_array(tmax, n, "tmax")
    return (lo if isinstance(lo, np.ndarray) else None, hi if isinstance(hi, np.ndarray) else None,
            lo if isinstance(lo, float) else 0.0, hi if isinstance(hi, float) else float("inf"))


class BBH:
    """A bounding-box hierarchy over a triangle mesh, built on construction.

    builder: 'median' (the article's: split at the median centroid along depth % 3) or
    'sah' (binned surface-area heuristic, split axis stored per node).
    leaf_size: median: split while a node holds more triangles; sah: largest leaf allowed.
    max_depth: levels at most (<= 64, the bit trail's width); a leaf is forced at the last.
    """

    def __init__(self, vertices, faces, builder: str = "median", leaf_size: int | None = None,
                 max_depth: int = _core.max_depth, sah_bins: int = 16,
                 sah_traversal_cost: float = DEFAULT_SAH_TRAVERSAL_COST):
        if builder not in BUILDERS:
            raise ValueError(f"unknown builder '{builder}' (expected one of {', '.join(BUILDERS)})")
        if leaf_size is None:
            leaf_size = DEFAULT_LEAF_SIZE[builder]
        if int(leaf_size) < 1:
            raise ValueError(f"leaf_size must be at least 1, got {leaf_size}")
        if not 1 <= int(max_depth) <= _core.max_depth:
            raise ValueError(f"max_depth must be between 1 and {_core.max_depth}, got {max_depth}")
        self.vertices, self.faces = as_mesh_arrays(vertices, faces)
        self.builder = builder
        self.leaf_size = int(leaf_size)
        self._tree = _core.Tree(self.vertices, self.faces, builder, int(leaf_size), int(max_depth),
                                int(sah_bins), float(sah_traversal_cost))

    node_count = property(lambda self: self._tree.node_count)
    leaf_count = property(lambda self: self._tree.leaf_count)
    depth = property(lambda self: self._tree.depth, doc="levels of the tree (a lone leaf: 1)")
    memory_bytes = property(lambda self: self._tree.memory_bytes)
    build_seconds = property(lambda self: self._tree.build_seconds)
    tri_count = property(lambda self: len(self.faces))

    def layout_bytes(self, traversal: str) -> int:
        """Bytes of the layout one traversal reads (binary nodes, vertices and ids; or the 4- or
        8-wide nodes and triangle blocks, 0 until that traversal has run). memory_bytes is the
        total of every layout built so far."""
        return int(self._tree.layout_bytes(traversal_id(traversal)))

    def node_table(self) -> dict:
        """The node array as NumPy arrays (a copy), for inspection and tests."""
        return {k: np.asarray(v) for k, v in self._tree.node_table().items()}

    def trace(self, origins, directions, tmin=None, tmax=None, traversal: str = "dirheur",
              counters: bool = False, robust: bool = False, any_hit: bool = False,
              threads: int | None = None, active=None) -> Hits:
        """Traces rays; origins and directions are (N, 3) arrays or Dr.Jit 3-vectors.

        Hits are accepted for tmin < t < tmax (defaults 0 and inf; scalars or per-ray arrays).
        Rays with a NaN/inf component or a zero direction miss. Directions need not be
        normalized: t is in units of the direction's length. With any_hit the first hit
        found in range is returned (shadow rays), not necessarily the closest.
        active: optional per-ray mask (bool array or Dr.Jit Bool); inactive rays are reported
        as misses and cost no box or triangle test (as do rays with tmax <= tmin).
        """
        tid = traversal_id(traversal)
        if _on_cuda_device(origins) or _on_cuda_device(directions):
            from . import cuda

            if active is not None:
                raise ValueError("active masks are supported on the CPU only; mask CUDA rays with tmax <= tmin")
            return cuda.trace(self, origins, directions, tmin, tmax, traversal=traversal, counters=counters,
                              robust=robust, any_hit=any_hit)
        o, d, n = _ray_components(origins, directions)
        mask = _active_mask(active, n)
        t = np.empty(n, np.float32)
        u = np.empty(n, np.float32)
        v = np.empty(n, np.float32)
        prim = np.empty(n, np.int32)
        box = np.zeros(n, np.uint32) if counters else None
        tri = np.zeros(n, np.uint32) if counters else None
        totals = _core.trace(
            self._tree, *o, *d,
            *_range_args(tmin, tmax, n),
            t, u, v, prim, box, tri, tid, bool(any_hit), bool(robust), bool(counters), _threads(threads), mask)
        return Hits(t, prim, u, v, box, tri, totals)

    def __repr__(self) -> str:
        return (f"BBH(triangles={self.tri_count}, builder='{self.builder}', nodes={self.node_count}, "
                f"depth={self.depth}, memory={self.memory_bytes / 1e6:.2f} MB)")


def _active_mask(active, n: int):
    """A contiguous uint8 view of the per-ray active mask (None: all rays active)."""
    if active is None:
        return None
    if _is_drjit(active):
        import drjit as dr

        dr.eval(active)
        active = np.from_dlpack(active)
    arr = np.asarray(active)
    if arr.shape == (1,) and n != 1:
        arr = np.broadcast_to(arr, (n,))
    if arr.shape != (n,):
        raise ValueError(f"active must have shape ({n},), got {arr.shape}")
    if arr.dtype == np.bool_:
        arr = arr.view(np.uint8) if arr.flags.c_contiguous else arr.astype(np.uint8)
    elif arr.dtype != np.uint8:
        arr = (arr != 0).astype(np.uint8)
    return np.ascontiguousarray(arr)


def _threads(threads) -> int:
    if threads is None:
        return 0  # all hardware threads
    if int(threads) < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    return int(threads)


def brute_force(vertices, faces, origins, directions, tmin=None, tmax=None, robust: bool = False,
                any_hit: bool = False, precision: str = "float32", threads: int | None = None) -> Hits:
    """Reference: every ray against every triangle. precision='float64' intersects the
    float32 inputs in double precision (watertight), the yardstick for error measurement."""
    vs, fs = as_mesh_arrays(vertices, faces)
    o, d, n = _ray_components(origins, directions)
    args = _range_args(tmin, tmax, n)
    dtype = {"float32": np.float32, "float64": np.float64}.get(precision)
    if dtype is None:
        raise ValueError(f"precision must be 'float32' or 'float64', got '{precision}'")
    t, u, v = (np.empty(n, dtype) for _ in range(3))
    prim = np.empty(n, np.int32)
    if dtype is np.float64:
        _core.brute_force_f64(vs, fs, *o, *d, *args, t, u, v, prim, _threads(threads))
    else:
        _core.brute_force(vs, fs, *o, *d, *args, t, u, v, prim, bool(robust), bool(any_hit), _threads(threads))
    return Hits(t, prim, u, v)


def isa() -> str:
    """The CPU instruction set that traces use now: 'avx512', 'avx2' (8-wide traversal),
    'default' (the portable build: SSE for the 4-wide one) or 'scalar' (the GPU's plain loops)."""
    return _core.isa()


def supported_isas() -> list[str]:
    """Instruction sets this binary has and this CPU runs, in rising order."""
    return list(_core.supported_isas())


def set_isa(name: str) -> str:
    """Forces the instruction set of later traces (the environment variable BBH_ISA does the
    same at import); returns the previous one. Raises ValueError for one this CPU lacks."""
    previous = _core.isa()
    _core.set_isa(str(name))
    return previous
