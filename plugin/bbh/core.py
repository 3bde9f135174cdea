"""bbh.BBH: the Python face of the C++ core (build on construction, trace batches of rays)."""
from __future__ import annotations

import numpy as np

from . import _core
from .arrays import is_drjit, on_cuda_device, range_args, ray_components
from .hit_arrays import check_output, drjit_float_type, host_hit_arrays
from .hits import Hits
from .names import BUILDERS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS, traversal_id
from .params import check_flag, check_int_range
from .validation import as_mesh_arrays

__all__ = ["BBH", "Hits", "brute_force", "TRAVERSALS", "BUILDERS", "SCENE_BUILDER", "SCENE_TRAVERSAL",
           "DEFAULT_LEAF_SIZE", "DEFAULT_SAH_TRAVERSAL_COST", "traversal_id"]

# Ranges checked before the values reach C++ (where an out-of-range integer gives nanobind's
# signature dump, and a huge bin count minutes of building).
MAX_THREADS = 1024
MAX_SAH_BINS = 1024
MAX_LEAF_SIZE = 2**31 - 1

# Builder -> leaf size where none is given: the core's table (kDefaultLeafSizes in
# cuda_core/src/mesh_accel.h, which the plugin's MeshAccel uses too, with the reasons).
DEFAULT_LEAF_SIZE = dict(_core.default_leaf_size)
# A node visit priced at 8 triangle tests, for the same reason as sah's leaves of up to 8: the
# 8-wide traversal (the scenes' default) tests eight triangles, or a node's eight boxes, in one
# SIMD step; measured against 2, 4 and 12 (README, "Defaults").
DEFAULT_SAH_TRAVERSAL_COST = 8.0


class BBH:
    """A bounding-box hierarchy over a triangle mesh, built on construction.

    builder: 'median' (the article's: split at the median centroid along depth % 3) or
    'sah' (binned surface-area heuristic, split axis stored per node) or 'sbvh' (binned SAH
    with spatial splits: a triangle may be referenced by several leaves, each bounding only its
    part inside; at most 30 % more references than triangles).
    leaf_size: median: split while a node holds more triangles; sah: largest leaf allowed.
    max_depth: levels at most (<= 64, the bit trail's width); a leaf is forced at the last.
    """

    def __init__(self, vertices, faces, builder: str = "median", leaf_size: int | None = None,
                 max_depth: int = _core.max_depth, sah_bins: int = 16,
                 sah_traversal_cost: float = DEFAULT_SAH_TRAVERSAL_COST):
        check_environment()
        if builder not in BUILDERS:
            raise ValueError(f"unknown builder '{builder}' (expected one of {', '.join(BUILDERS)})")
        if leaf_size is None:
            leaf_size = DEFAULT_LEAF_SIZE[builder]
        leaf_size = check_int_range(leaf_size, "leaf_size", 1, MAX_LEAF_SIZE)
        max_depth = check_int_range(max_depth, "max_depth", 1, _core.max_depth)
        sah_bins = check_int_range(sah_bins, "sah_bins", 2, MAX_SAH_BINS)
        if not (isinstance(sah_traversal_cost, (int, float, np.floating, np.integer))
                and np.isfinite(sah_traversal_cost) and sah_traversal_cost >= 0):
            raise ValueError(f"sah_traversal_cost must be a finite number >= 0, got {sah_traversal_cost!r}")
        v, f = as_mesh_arrays(vertices, faces)
        # The tree holds its own copy of the triangles: so do these attributes (never the
        # caller's arrays, whose later changes the tree would not see).
        self.vertices, self.faces = np.array(v, copy=True), np.array(f, copy=True)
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

    def refit(self, vertices) -> float:
        """Moves the mesh's vertices (same count, same faces) and refits the tree: the
        structure is kept, the triangles and every box are recomputed bottom up, in every
        layout built so far. Returns its seconds. Hits are exact for the new positions, but a
        tree refitted far from the positions it was built for traces slower: compare
        sah_cost() before and after, and build a new BBH when it has grown much. An 'sbvh'
        tree's leaves bound the part of each triangle a spatial split cut inside the region of
        that split's planes, so a refit to the same positions keeps its cost."""
        shape = np.shape(vertices)
        if shape != self.vertices.shape:
            raise ValueError(f"refit needs the same vertex count: the tree was built over {len(self.vertices)} "
                             f"vertices, got an array of shape {shape} (build a new BBH for another mesh)")
        v, _ = as_mesh_arrays(vertices, self.faces)
        self.vertices = np.array(v, copy=True)
        return float(self._tree.refit(self.vertices, self.faces))

    def sah_cost(self, traversal: str = "wide8") -> float:
        """Surface-area cost of the layout a traversal reads (node visits and leaf steps weighted
        by box area, relative to the root's): only its ratio to another tree's means something."""
        return float(self._tree.sah_cost(traversal_id(traversal)))

    def node_table(self) -> dict:
        """The node array as NumPy arrays (a copy), for inspection and tests."""
        return {k: np.asarray(v) for k, v in self._tree.node_table().items()}

    def trace(self, origins, directions, tmin=None, tmax=None, traversal: str = "dirheur",
              counters: bool = False, robust: bool = False, any_hit: bool = False,
              threads: int | None = None, active=None, output: str | None = None, progress=None) -> Hits:
        """Traces rays; origins and directions are (N, 3) arrays or Dr.Jit 3-vectors.

        Hits are accepted for tmin < t < tmax (defaults 0 and inf; scalars or per-ray arrays).
        Rays with a NaN/inf component or a zero direction miss. Directions need not be
        normalized: t is in units of the direction's length. With any_hit the first hit
        found in range is returned (shadow rays), not necessarily the closest.
        active: optional per-ray mask (bool array or Dr.Jit Bool); inactive rays are reported
        as misses and cost no box or triangle test (as do rays with tmax <= tmin).
        output: None (NumPy hits for host rays, arrays of the rays' library for CUDA rays),
        'numpy', or 'drjit': Dr.Jit arrays of the rays' variant (Float, Int32, UInt32) that the
        core writes in place, for Dr.Jit rays on either backend.
        progress: optional callable(done, total) called with rays traced so far, about every
        0.1 s of a long CPU trace. Ctrl-C stops a CPU trace between blocks of rays
        (KeyboardInterrupt).
        """
        counters, robust = check_flag(counters, "counters"), check_flag(robust, "robust")
        any_hit = check_flag(any_hit, "any_hit")
        if progress is not None and not callable(progress):
            raise TypeError(f"progress must be a callable(done, total) or None, got {progress!r}")
        tid = traversal_id(traversal)
        check_output(output)
        if on_cuda_device(origins) or on_cuda_device(directions):
            from . import cuda

            if active is not None:
                raise ValueError("active masks are supported on the CPU only; mask CUDA rays with tmax <= tmin")
            if output == "numpy":
                raise ValueError("CUDA rays give device arrays; output='numpy' is for host rays")
            if output == "drjit" and not (is_drjit(origins) and is_drjit(directions)):
                raise ValueError("output='drjit' needs Dr.Jit rays; these CUDA rays come from another library")
            return cuda.trace(self, origins, directions, tmin, tmax, traversal=traversal, counters=counters,
                              robust=robust, any_hit=any_hit)
        float_type = drjit_float_type(origins, directions) if output == "drjit" else None
        o, d, n = ray_components(origins, directions)
        mask = _active_mask(active, n)
        out = host_hit_arrays(n, bool(counters), float_type)
        lo, hi, lo_s, hi_s = range_args(tmin, tmax, n)
        totals = _core.trace(
            self._tree, ox=o[0], oy=o[1], oz=o[2], dx=d[0], dy=d[1], dz=d[2], tmin=lo, tmax=hi,
            tmin_default=lo_s, tmax_default=hi_s, **out,
            traversal=tid, any_hit=any_hit, robust=robust, counters=counters,
            threads=_threads(threads), active=mask, progress=progress)
        return Hits(out["t"], out["prim"], out["u"], out["v"], out["box_tests"], out["tri_tests"], totals)

    def __repr__(self) -> str:
        return (f"BBH(triangles={self.tri_count}, builder='{self.builder}', nodes={self.node_count}, "
                f"depth={self.depth}, memory={self.memory_bytes / 1e6:.2f} MB)")


def _active_mask(active, n: int):
    """A contiguous uint8 view of the per-ray active mask (None: all rays active)."""
    if active is None:
        return None
    if is_drjit(active):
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
    return check_int_range(threads, "threads", 1, MAX_THREADS)


def brute_force(vertices, faces, origins, directions, tmin=None, tmax=None, robust: bool = False,
                any_hit: bool = False, precision: str = "float32", threads: int | None = None,
                frame: bool = True) -> Hits:
    """Reference: every ray against every triangle. precision='float64' intersects the
    float32 inputs in double precision (watertight), the yardstick for error measurement.
    float32 is the traversals' own arithmetic (their frame, fast mode's far-origin and t
    refinements), with which they agree exactly; frame=False instead runs the plain float32
    tests on the inputs as given, a reference that shares none of that machinery."""
    check_environment()
    robust, any_hit = check_flag(robust, "robust"), check_flag(any_hit, "any_hit")
    frame = check_flag(frame, "frame")
    vs, fs = as_mesh_arrays(vertices, faces)
    o, d, n = ray_components(origins, directions)
    args = range_args(tmin, tmax, n)
    dtype = {"float32": np.float32, "float64": np.float64}.get(precision)
    if dtype is None:
        raise ValueError(f"precision must be 'float32' or 'float64', got '{precision}'")
    t, u, v = (np.empty(n, dtype) for _ in range(3))
    prim = np.empty(n, np.int32)
    if dtype is np.float64:
        _core.brute_force_f64(vs, fs, *o, *d, *args, t, u, v, prim, _threads(threads))
    else:
        _core.brute_force(vs, fs, *o, *d, *args, t, u, v, prim, robust, any_hit, _threads(threads), frame=frame)
    return Hits(t, prim, u, v)


def environment_problem() -> str | None:
    """What is wrong with $BBH_ISA or $BBH_PACKETS (read when the core loads: an instruction set
    set_isa would reject, a BBH_PACKETS that is not 0/1/true/false/on/off/yes/no), or None."""
    return _core.environment_problem() or None


def check_environment() -> None:
    """ValueError naming $BBH_ISA / $BBH_PACKETS when either is set to something unusable
    (the core would otherwise go on with its defaults without a word)."""
    problem = environment_problem()
    if problem:
        raise ValueError(problem)


def isa() -> str:
    """The CPU instruction set that traces use now: 'avx512', 'avx2' (8-wide traversal),
    'default' (the portable build: SSE for the 4-wide one) or 'scalar' (the GPU's plain loops)."""
    return _core.isa()


def isa_compiler() -> str:
    """The compiler that built the current instruction set's traversals, e.g. 'clang 14.0.6' (the
    SIMD units build with clang++ where it is installed: cmake/simd_compiler.cmake)."""
    return _core.isa_compiler()


def supported_isas() -> list[str]:
    """Instruction sets this binary has and this CPU runs, in rising order."""
    return list(_core.supported_isas())


def packets() -> bool:
    """Whether the 8-wide CPU traversal traces coherent groups of eight rays as packets."""
    return bool(_core.packets())


def set_packets(enabled: bool) -> bool:
    """Turns packet tracing on or off for later traces (the environment variable BBH_PACKETS=0
    turns it off at import); returns the previous setting. Hits are the same either way (the
    one-ray path is what the counting mode and the scalar ISA always run)."""
    enabled = check_flag(enabled, "enabled")
    previous = packets()
    _core.set_packets(enabled)
    return previous


def interval_packets() -> bool:
    """Whether fast mode's coherent groups of rays (a pixel's camera rays, its shadow rays
    toward one light) are traced by the interval test (wide8_frustum.h), else by the packet
    traversal (wide8_packet.h)."""
    return bool(_core.interval_packets())


def set_interval_packets(enabled: bool) -> bool:
    """Turns the interval test of coherent groups on or off for later traces; returns the
    previous setting. Hits are the same either way: a benchmark switch
    (python -m bbh.comparisons.packet_benchmark)."""
    enabled = check_flag(enabled, "enabled")
    previous = interval_packets()
    _core.set_interval_packets(enabled)
    return previous


def set_isa(name: str) -> str:
    """Forces the instruction set of later traces (the environment variable BBH_ISA does the
    same at import); returns the previous one. Raises ValueError for one this CPU lacks."""
    previous = _core.isa()
    _core.set_isa(str(name))
    return previous
