"""The stability cases: each is a function (rays, rng) -> list[Part] plus a stated criterion.

A Part is one mesh with one ray batch and what the rays must do:
  expect = "hit"        every ray must hit (closed mesh from inside, interior shared edge):
                        any miss is a leak, no reference needed;
  expect = "miss"       no ray may hit (degenerate triangles, invalid rays): any hit is false;
  expect = "reference"  the float64 reference decides: a miss where it hits is a leak, a hit
                        where it misses is a false hit;
  expect = bool array   per ray: True must hit, False must miss.
"""
from __future__ import annotations

import numpy as np

from . import geometry as g
from . import cases_fast_mode as fm
from .part import Case, Part, split

F32 = np.float32


_split = split


# -- 1 ------------------------------------------------------------------------------------
def _torus_inside(rng, n, targets_phi, major=1.0, minor=0.4, minor_sections=16):
    """Points inside the torus tube near the given major angles."""
    phi = targets_phi + rng.uniform(-0.05, 0.05, n)
    r_in = minor * np.cos(np.pi / minor_sections) * 0.8  # inside the polygonal tube
    rad = r_in * np.sqrt(rng.random(n))
    ang = rng.uniform(0, 2 * np.pi, n)
    ring = major + rad * np.cos(ang)
    return np.stack([ring * np.cos(phi), ring * np.sin(phi), rad * np.sin(ang)], 1)


def closed_edges_vertices(n, rng):
    parts = []
    n_ico, n_cube, n_torus = _split(n, 3)
    v, f = g.icosphere(3)
    o = g.in_ball(rng, n_ico, 0.8)  # the inscribed radius of the subdivided icosphere is ~0.99
    parts.append(Part("icosphere", v, f, *g.aim(o, g.edge_and_vertex_targets(rng, v, f, n_ico)), expect="hit"))
    v, f = g.cube(2)
    o = rng.uniform(-0.9, 0.9, (n_cube, 3))
    parts.append(Part("cube", v, f, *g.aim(o, g.edge_and_vertex_targets(rng, v, f, n_cube)), expect="hit"))
    v, f = g.torus()
    t = g.edge_and_vertex_targets(rng, v, f, n_torus)
    o = _torus_inside(rng, n_torus, np.arctan2(t[:, 1], t[:, 0]))
    parts.append(Part("torus", v, f, *g.aim(o, t), expect="hit"))
    return parts


# -- 2 ------------------------------------------------------------------------------------
def mitsuba_test10_rays() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mitsuba's test10_embree_robust_flag: a unit quad rotated 90 degrees about (1,1,1) and
    32 x 32 rays from cosine-hemisphere directions aimed at its centre, which lies on the
    shared diagonal. Generated with Mitsuba's own float32 arithmetic where Mitsuba is
    installed (the rays' last bits decide which leak: 178 of them in Embree's fast mode), else
    with a NumPy port (float64 math rounded to float32; about 24 leak there)."""
    try:
        return _mitsuba_test10_rays_mitsuba()
    except ImportError:
        return _mitsuba_test10_rays_numpy()


def _mitsuba_test10_rays_mitsuba():
    from bbh.mitsuba.variants import use_variant

    mi = use_variant()
    import drjit as dr

    rot = mi.Transform4f().rotate(dr.normalize(mi.Vector3f(1, 1, 1)), 90)
    quad = rot @ mi.Vector3f([0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0])
    u, v = dr.meshgrid(dr.linspace(mi.Float, 0.05, 0.95, 32), dr.linspace(mi.Float, 0.05, 0.95, 32))
    d = mi.warp.square_to_cosine_hemisphere(mi.Vector2f(u, v))
    ray = rot @ mi.Ray3f(mi.Point3f(0.5, 0.5, 0.0) + d, -d)
    as_rows = lambda x: np.ascontiguousarray(np.array(x, np.float32).T)
    return as_rows(quad), np.array([[0, 1, 2], [1, 3, 2]], np.int32), as_rows(ray.o), as_rows(ray.d)


def _mitsuba_test10_rays_numpy():
    rot = g.rotation_about((1, 1, 1), 90.0)
    quad = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float64)
    v = (quad @ rot.T).astype(F32)
    f = np.array([[0, 1, 2], [1, 3, 2]], np.int32)
    lin = np.linspace(0.05, 0.95, 32, dtype=np.float32).astype(np.float64)
    uu, vv = np.meshgrid(lin, lin, indexing="xy")
    dx, dy = g.concentric_disk(uu.ravel(), vv.ravel())
    d = np.stack([dx, dy, np.sqrt(np.maximum(0.0, 1 - dx * dx - dy * dy))], 1).astype(F32).astype(np.float64)
    o_local = (np.array([0.5, 0.5, 0.0]) + d).astype(F32).astype(np.float64)
    o = (o_local @ rot.T).astype(F32)
    dirs = ((-d) @ rot.T).astype(F32)
    return v, f, o, dirs


def quad_diagonal(n, rng):
    v, f, o, d = mitsuba_test10_rays()
    parts = [Part("mitsuba_test10", v, f, o, d, expect="hit", info={"note": "fixed 1,024 rays"})]
    scales = (1e-6, 1e-3, 1.0, 1e3, 1e6)
    for s, k in zip(scales, _split(max(n - len(o), len(scales)), len(scales))):
        rot = g.random_rotation(rng)
        quad = np.array([[0, 0, 0], [s, 0, 0], [0, s, 0], [s, s, 0]], np.float64)
        vq = (quad @ rot.T).astype(F32)
        fq = np.array([[0, 1, 2], [1, 3, 2]], np.int32)
        w = rng.uniform(0.01, 0.99, k).astype(F32)
        target = (vq[1] * (F32(1) - w)[:, None] + vq[2] * w[:, None]).astype(F32)  # on the diagonal
        dl = g.unit_vectors(rng, k)
        dl[:, 2] = np.where(np.abs(dl[:, 2]) < 0.05, 0.05, dl[:, 2])  # not grazing; both sides
        dist = s * rng.uniform(0.1, 10.0, k)
        origin = target + ((dl / np.linalg.norm(dl, axis=1, keepdims=True)) @ rot.T) * dist[:, None]
        parts.append(Part(f"diagonal_scale_{s:g}", vq, fq, *g.aim(origin, target), expect="hit"))
    return parts


# -- 3 ------------------------------------------------------------------------------------
def grazing_thin(n, rng):
    """32 long thin triangles (length 1, width 1e-1..1e-4) placed and rotated at random; each
    ray aims at a point in one triangle's plane, half inside and half outside it, at an angle
    of 1e-1..1e-6 radians to the plane."""
    k = 32
    width = 10.0 ** rng.uniform(-4, -1, k)
    rots = [g.random_rotation(rng) for _ in range(k)]
    centres = rng.uniform(-10, 10, (k, 3))
    local = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], np.float64)
    tris = np.stack([(local * [1, w, 1]) @ r.T + c for w, r, c in zip(width, rots, centres)])
    v = tris.reshape(-1, 3).astype(F32)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    which = rng.integers(0, k, n)
    x = rng.uniform(0.0, 1.0, n)
    y = x * width[which] * rng.uniform(-0.5, 1.5, n)  # the triangle spans 0 <= y <= w x
    angle = 10.0 ** rng.uniform(-6, -1, n)
    az = rng.uniform(0, 2 * np.pi, n)
    dl = np.stack([np.cos(az) * np.cos(angle), np.sin(az) * np.cos(angle), np.sin(angle) * rng.choice([-1, 1], n)], 1)
    rot = np.stack(rots)[which]
    p = np.einsum("nij,nj->ni", rot, np.stack([x, y, np.zeros(n)], 1)) + centres[which]
    d = np.einsum("nij,nj->ni", rot, dl)
    o = p - 2.0 * d
    return [Part("thin_triangles", v, f, o.astype(F32), d.astype(F32), expect="reference",
                 info={"widths": [float(width.min()), float(width.max())], "angles_rad": [1e-6, 1e-1]})]


# -- 4 ------------------------------------------------------------------------------------
def _axis_dirs(rng, n, axis):
    """Unit axis directions with the other two components +0 or -0 at random."""
    d = np.where(rng.random((n, 3)) < 0.5, F32(0.0), F32(-0.0)).astype(F32)
    d[np.arange(n), axis] = rng.choice(np.array([-1.0, 1.0], F32), n)
    return d


def axis_aligned(n, rng):
    v, f = g.cube(2)  # grid lines at -1, -0.5, 0, 0.5, 1
    grid = np.array([-0.5, 0.0, 0.5], F32)
    n_in, n_face, n_out = _split(n, 3)

    def coords(k, on_grid_fraction=0.5):
        c = rng.uniform(-0.95, 0.95, (k, 3)).astype(F32)
        snap = rng.random((k, 3)) < on_grid_fraction
        return np.where(snap, rng.choice(grid, (k, 3)), c).astype(F32)

    # inside: must hit; on grid lines the hit is exactly on a face's edge or vertex
    axis = rng.integers(0, 3, n_in)
    parts = [Part("inside_axis", v, f, coords(n_in), _axis_dirs(rng, n_in, axis), expect="hit")]
    # in a face plane, moving along the face: the float64 reference decides
    axis = rng.integers(0, 3, n_face)
    normal_axis = (axis + rng.integers(1, 3, n_face)) % 3
    o = coords(n_face)
    o[np.arange(n_face), normal_axis] = rng.choice(np.array([-1.0, 1.0], F32), n_face)
    parts.append(Part("along_faces", v, f, o, _axis_dirs(rng, n_face, axis), expect="reference"))
    # from outside along an axis onto the faces (grid lines, edges, corners included)
    axis = rng.integers(0, 3, n_out)
    d = _axis_dirs(rng, n_out, axis)
    o = coords(n_out)
    o[rng.random((n_out, 3)) < 0.1] = F32(1.0)
    o[np.arange(n_out), axis] = -3.0 * d[np.arange(n_out), axis]
    parts.append(Part("outside_axis", v, f, o.astype(F32), d, expect="reference"))
    return parts


# -- 5 ------------------------------------------------------------------------------------
FAR_SCALED = ((1e3, 1.0), (1e5, 1.0), (1e7, 100.0), (0.0, 1e-12), (0.0, 1e-6), (0.0, 1e6), (0.0, 1e12),
              (1e6, 10.0))


def far_and_scaled(n, rng):
    """A closed icosphere translated by T along (1, 1, 1)/sqrt(3) and scaled to radius R (float32
    vertices: at T = 1e7 the vertices snap to a grid of spacing 1, hence R = 100 there); rays
    from inside at its vertices and edges. Any miss is a leak."""
    parts = []
    base_v, f = g.icosphere(2)
    axis = np.ones(3) / np.sqrt(3.0)
    for (tr, r), k in zip(FAR_SCALED, _split(n, len(FAR_SCALED))):
        centre = axis * tr
        v = (base_v.astype(np.float64) * r + centre).astype(F32)
        o = (centre + g.in_ball(rng, k, 0.5 * r)).astype(F32)
        parts.append(Part(f"T{tr:g}_R{r:g}", v, f, *g.aim(o, g.edge_and_vertex_targets(rng, v, f, k)),
                          expect="hit"))
    return parts


# -- 6 ------------------------------------------------------------------------------------
def degenerate(n, rng):
    """Zero-area triangles only: repeated vertices and exactly collinear vertices (dyadic
    coordinates, so that a + k v is exact in float32). Rays aim at points of the segments."""
    k = 64
    a = (rng.integers(-1024, 1024, (k, 3)) / 1024.0).astype(F32)
    step = (rng.integers(-256, 256, (k, 3)) / 1024.0).astype(F32)
    step[np.all(step == 0, axis=1)] = F32(0.25)
    kind = np.arange(k) % 4
    p0 = a
    p1 = np.where((kind == 0)[:, None], a, a + step)          # 0: (a, a, a+2s): repeated
    p2 = np.where((kind == 3)[:, None], a, a + 2 * step)      # 3: (a, a+s, a): repeated
    p1 = np.where((kind == 2)[:, None], a + 3 * step, p1)     # 2: (a, a+3s, a+2s): collinear, shuffled
    tris = np.stack([p0, p1, p2], 1).astype(F32)
    tris[::16] = a[::16, None, :]                              # some collapse to a point
    v = tris.reshape(-1, 3)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    which = rng.integers(0, k, n)
    s = rng.choice(np.array([0.0, 0.5, 1.0, 1.5, 2.0], F32), n)
    s = np.where(rng.random(n) < 0.5, s, rng.uniform(0, 2, n).astype(F32))
    target = (a[which] + s[:, None] * step[which]).astype(F32)
    o = target + g.unit_vectors(rng, n) * rng.uniform(0.1, 3.0, n)[:, None]
    return [Part("zero_area", v, f, *g.aim(o, target), expect="miss")]


# -- 7 ------------------------------------------------------------------------------------
DEEP_BUILDERS = (("median", {}), ("sah", {}), ("sah", {"sah_bins": 2}))


def _tri_at(c, s):
    return np.stack([c + s * np.array([1.0, 0, 0]), c + s * np.array([0, 1.0, 0]), c + s * np.array([0, 0, 1.0])])


def deep_trees(n, rng):
    """Inputs that drive the SAH builder deep: a chain of triangles at 2^k (1,1,1), k = 40..-100,
    each 1/8 of its distance in size (SAH peels a few off per level: depth 51 with 16 bins,
    and the 141 binades would need 141 levels with 2 bins: the builder's 64-level cap forces
    a leaf), and 1,000 triangles sharing one centroid (no plane separates them). Rays start
    near the triangle they aim at (at its own scale)."""
    n_chain, n_eq = _split(n, 2)
    ks = np.arange(40, -101, -1, dtype=np.float64)
    c = 2.0 ** ks
    tris = np.concatenate([_tri_at(np.full(3, ci), ci / 8.0) for ci in c])
    v = tris.astype(F32)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    which = rng.integers(0, len(ks), n_chain)
    b = rng.dirichlet(np.ones(3), n_chain).astype(F32)
    tri = v[f[which]]
    target = (tri * b[:, :, None]).sum(axis=1).astype(F32)
    o = (target + c[which, None] * np.array([0.7, -0.4, 0.5]) * rng.uniform(0.5, 2.0, n_chain)[:, None]).astype(F32)
    parts = [Part("geometric_chain", v, f, *g.aim(o, target), expect="reference", builders=DEEP_BUILDERS,
                  all_traversals=True)]
    m = 1000
    d1, d2 = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    v = np.stack([d1, d2, -d1 - d2], 1).reshape(-1, 3).astype(F32)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    o = (g.unit_vectors(rng, n_eq) * 6.0).astype(F32)
    target = g.in_ball(rng, n_eq, 1.0)
    parts.append(Part("equal_centroids", v, f, *g.aim(o, target), expect="reference", builders=DEEP_BUILDERS,
                      all_traversals=True))
    return parts


# -- 8 ------------------------------------------------------------------------------------
SECONDARY_OFFSET = 1e-4


def secondary_rays(n, rng):
    """Rays leaving points of a closed icosphere (radius 1), computed in float32 from random
    barycentrics, half outward and half inward, scored against the float64 reference. A hit
    on the starting triangle, or on any triangle nearer than the offset 1e-4, is a
    self-intersection (with tmin = 1e-4 only the first kind is possible)."""
    v, f = g.icosphere(3)
    tri = v[f].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    parts = []
    for tmin, k in zip((0.0, SECONDARY_OFFSET), _split(n, 2)):
        src = rng.integers(0, len(f), k).astype(np.int32)
        b = rng.dirichlet(np.ones(3), k).astype(F32)
        o = (v[f[src]] * b[:, :, None]).sum(axis=1).astype(F32)
        d = g.unit_vectors(rng, k)
        cos = (d * normal[src]).sum(axis=1)
        d[np.abs(cos) < 0.05] = normal[src][np.abs(cos) < 0.05]
        name = "no_offset" if tmin == 0 else f"tmin_{tmin:g}"
        # Expect is the reference: an inward ray from within rounding of an edge can leave
        # again through the neighbour before tmin and then rightly miss.
        parts.append(Part(name, v, f, o, d.astype(F32), expect="reference", tmin=tmin, source_prim=src,
                          self_hit_t=SECONDARY_OFFSET, scored=tmin > 0))
    return parts


# -- 9 ------------------------------------------------------------------------------------
def invalid_inputs(n, rng):
    """Rays with NaN/inf components, zero directions, NaN or inverted [tmin, tmax] (must miss),
    mixed with valid rays from inside a closed icosphere (must hit); and a mesh with NaN and
    inf vertices (a clear error or defined results, never a crash or NaN)."""
    v, f = g.icosphere(2)
    k = max(n // 2, 16)
    o = g.in_ball(rng, k, 0.5).astype(F32)
    d = g.unit_vectors(rng, k).astype(F32)
    tmin = np.zeros(k, F32)
    tmax = np.full(k, np.inf, F32)
    kinds = ("nan_origin", "inf_origin", "nan_direction", "inf_direction", "zero_direction", "nan_tmin",
             "nan_tmax", "tmax_-inf", "tmin_gt_tmax", "valid")
    kind = rng.integers(0, len(kinds), k)
    comp = rng.integers(0, 3, k)
    rows = np.arange(k)
    for i, name in enumerate(kinds):
        m = kind == i
        if name == "nan_origin":
            o[rows[m], comp[m]] = np.nan
        elif name == "inf_origin":
            o[rows[m], comp[m]] = rng.choice([np.inf, -np.inf], m.sum())
        elif name == "nan_direction":
            d[rows[m], comp[m]] = np.nan
        elif name == "inf_direction":
            d[rows[m], comp[m]] = rng.choice([np.inf, -np.inf], m.sum())
        elif name == "zero_direction":
            d[m] = np.where(rng.random((m.sum(), 3)) < 0.5, F32(0.0), F32(-0.0))
        elif name == "nan_tmin":
            tmin[m] = np.nan
        elif name == "nan_tmax":
            tmax[m] = np.nan
        elif name == "tmax_-inf":
            tmax[m] = -np.inf
        elif name == "tmin_gt_tmax":
            tmin[m], tmax[m] = 2.0, 1.0
    parts = [Part("invalid_rays", v, f, o, d, expect=kind == kinds.index("valid"), tmin=tmin, tmax=tmax,
                  info={"kinds": {name: int((kind == i).sum()) for i, name in enumerate(kinds)}})]
    # Vertices: the icosphere with a few vertices replaced by NaN or inf; rays from far outside
    # at the triangles that keep finite vertices.
    vb = v.copy()
    bad = rng.choice(len(v), 4, replace=False)
    vb[bad[:2], 0] = np.nan
    vb[bad[2], 1] = np.inf
    vb[bad[3], 2] = -np.inf
    good = np.flatnonzero(~np.isin(f, bad).any(axis=1))
    k2 = max(n - k, 16)
    which = good[rng.integers(0, len(good), k2)]
    target = (v[f[which]] * rng.dirichlet(np.ones(3), k2).astype(F32)[:, :, None]).sum(axis=1)
    normal = target / np.linalg.norm(target, axis=1, keepdims=True)
    o2 = target + 3.0 * normal
    parts.append(Part("invalid_vertices", vb, f, *g.aim(o2, target), expect="hit", error_ok=True,
                      info={"bad_vertices": bad.tolist()}))
    return parts


CASES = {c.name: c for c in (
    Case("closed_edges_vertices", "1 rays from inside closed meshes at shared edges and vertices",
         "no leaks (closed mesh, origin inside: every miss is a leak)", closed_edges_vertices),
    Case("quad_diagonal", "2 quad diagonal: Mitsuba test10 and shared edges at scales 1e-6..1e6",
         "no leaks (every ray aims at the interior shared edge)", quad_diagonal),
    Case("grazing_thin", "3 grazing rays (1e-6..1e-1 rad) on long thin triangles",
         "no false hits and no misses against float64", grazing_thin, must_be_zero=("false_hits", "leaks")),
    Case("axis_aligned", "4 axis-aligned rays (+-0 components), rays along cube faces",
         "no leaks and no false hits against float64", axis_aligned, must_be_zero=("leaks", "false_hits")),
    Case("far_and_scaled", "5 meshes translated to 1e3..1e7 and scaled 1e-12..1e12",
         "no leaks; t error p99.9 <= 1e-5", far_and_scaled, t_p999_max=1e-5),
    Case("degenerate", "6 degenerate triangles (repeated, collinear vertices)",
         "never a hit, never NaN", degenerate, must_be_zero=("false_hits", "nan")),
    Case("deep_trees", "7 deep trees: geometric chain (SAH depth 51; 64 = cap) and 1,000 equal centroids",
         "build terminates; ours: every traversal and builder equals its brute force; no leaks or "
         "false hits against float64", deep_trees, must_be_zero=("leaks", "false_hits", "bf_mismatch")),
    Case("secondary_rays", "8 rays leaving a surface, without and with tmin = 1e-4",
         "with the tmin offset: no self-intersections, leaks or false hits (tmin = 0 is reported only)",
         secondary_rays, must_be_zero=("self_hits", "leaks", "false_hits")),
    Case("invalid_inputs", "9 NaN/inf rays and vertices, zero directions, bad [tmin, tmax]",
         "invalid rays miss, valid ones hit, no NaN; bad vertices: a clear error or defined results",
         invalid_inputs, must_be_zero=("leaks", "false_hits", "nan")),
    Case("shrinking_stack", "10 stacks of triangles shrinking 0.97x..0.9x each (sizes 1 to 1e-40)",
         "no leaks and no false hits against float64", fm.shrinking_stacks, must_be_zero=("leaks", "false_hits")),
    Case("offset_packets", "11 meshes offset to 1e3..1e7, rays in groups of 8 from one origin (packets)",
         "no leaks and no false hits against float64 (rays aim inside triangles); ours: every traversal "
         "(8-wide packets included) equals its brute force", fm.offset_packets,
         must_be_zero=("leaks", "false_hits", "bf_mismatch")),
    Case("far_origins", "12 origins 32..1e14 extents away (unit icosahedron from 1e9; scales 1e-20, 1e20)",
         "no false hits and no leaks against float64", fm.far_origins, must_be_zero=("false_hits", "leaks")),
    Case("hit_distance", "13 camera rays into 2,000 small bricks (grazing faces), also moved to 1e3",
         "t error p99.9 <= 3e-7", fm.hit_distance, must_be_zero=(), t_p999_max=3e-7),
)}
