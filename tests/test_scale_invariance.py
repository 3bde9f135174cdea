"""Fast mode (Moller-Trumbore) agrees with the float64 reference at every scale float32 can hold.

The tree stores the mesh times a power of two chosen from its bounds and maps each ray the same
way (issue 14): before, an icosahedron scaled by 1e13 missed every ray in fast mode (a product of
three coordinates overflowed) and at 1e-15 t was 45 % off (underflow).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

import bbh
from bbh.meshes import bounding_sphere

# The issue's scales, and the ends of float32's normal range (at 1e38 every ray missed before).
# Below ~1e-35 the mesh's own coordinates and t become subnormal: float32 cannot hold them.
SCALES = (1e-35, 1e-30, 1e-15, 1e-5, 1.0, 1e5, 1e13, 1e30, 1e38)
MESHES = ("ico", "suzanne", "bunny")
RAYS = {"ico": 20_000, "suzanne": 20_000, "bunny": 2_000}  # the bunny's float64 reference is slow

# A ray is "grazing" when it meets the surface at less than ~0.6 degrees (|cos| of the angle
# between the direction and the normal below 1e-2), "at an edge" when its smallest barycentric
# coordinate is below 1e-4: there float32 and float64 may legitimately disagree.
GRAZING_COS = 1e-2
EDGE_BARY = 1e-4


def unit_rays(vertices: np.ndarray, n: int, seed: int = 11):
    """Rays in float64 for the mesh at scale 1: half the article's sphere scheme (two points on
    the sphere of 1.1 x the bounding radius), half from a box around the mesh in random
    directions. Scaled copies of these are the same rays at another scale."""
    rng = np.random.default_rng(seed)
    v = vertices.astype(np.float64)
    c, r = bounding_sphere(v)
    r *= 1.1
    m = n // 2
    a = rng.normal(size=(m, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = rng.normal(size=(m, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    o1 = c + r * a
    d1 = (c + r * (b - a)) - o1
    lo, hi = v.min(axis=0), v.max(axis=0)
    o2 = rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), size=(n - m, 3))
    d2 = rng.normal(size=(n - m, 3))
    o = np.concatenate([o1, o2])
    d = np.concatenate([d1, d2])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d


@functools.lru_cache(maxsize=None)
def scaled_case(mesh: str, scale: float):
    v0, f = bbh.named_mesh(mesh)
    o, d = unit_rays(v0, RAYS[mesh])
    v = (v0.astype(np.float64) * scale).astype(np.float32)
    o = (o * scale).astype(np.float32)
    d = d.astype(np.float32)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    return v, f, o, d, ref


def _cos_to_normal(v, f, prim, d):
    tri = v.astype(np.float64)[f[prim]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dd = d.astype(np.float64)
    return np.abs((n * dd).sum(axis=1)) / np.linalg.norm(dd, axis=1)


def _edge_or_grazing(v, f, d, hits) -> np.ndarray:
    """Per ray: its hit (in `hits`) lies near an edge or grazes the surface."""
    out = np.zeros(len(d), bool)
    k = hits.prim >= 0
    u, w = hits.u[k].astype(np.float64), hits.v[k].astype(np.float64)
    edge = np.minimum(np.minimum(u, w), 1 - u - w) < EDGE_BARY
    out[k] = edge | (_cos_to_normal(v, f, hits.prim[k], d[k]) < GRAZING_COS)
    return out


def t_error(v, ref, got, rays) -> np.ndarray:
    """Relative t error on `rays`, relative to max(t, 1 % of the bounding radius): the float32
    ray origin alone carries a rounding of ~6e-8 x its magnitude, which for a ray starting
    right at the surface (t -> 0) is no fraction of t at all; from 1 % of the radius on this
    is the plain relative error."""
    _, r = bounding_sphere(v)
    denom = np.maximum(ref.t[rays], 0.01 * r)
    return np.abs(got.t[rays].astype(np.float64) - ref.t[rays]) / denom


def check_against_reference(v, f, d, ref, got, label: str) -> None:
    assert ref.hit.mean() > 0.3, f"{label}: the ray set must hit the mesh often"
    excused = _edge_or_grazing(v, f, d, ref) | _edge_or_grazing(v, f, d, got)
    differ = got.hit != ref.hit
    bad = differ & ~excused
    assert not bad.any(), (f"{label}: {bad.sum()} of {len(d)} rays differ in hit/miss from the float64 "
                           f"reference away from edges and grazing angles (first: {np.flatnonzero(bad)[:5]})")
    assert differ.mean() < 1e-3, f"{label}: {differ.sum()} hit/miss differences in all"
    rel = t_error(v, ref, got, got.hit & ref.hit & ~excused)
    assert rel.max() <= 1e-5, f"{label}: relative t error {rel.max():.3g} > 1e-5"


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("mesh", MESHES)
def test_fast_mode_matches_float64_at_every_scale(mesh, scale):
    v, f, o, d, ref = scaled_case(mesh, scale)
    for builder in ("median", "sah"):
        bvh = bbh.BBH(v, f, builder=builder)
        for traversal in ("baseline", "dirheur", "wide"):
            got = bvh.trace(o, d, traversal=traversal)
            check_against_reference(v, f, d, ref, got, f"{mesh} x {scale:g}, {builder}/{traversal} fast")


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("mesh", MESHES)
def test_robust_mode_is_the_float64_classification_at_every_scale(mesh, scale):
    v, f, o, d, ref = scaled_case(mesh, scale)
    got = bbh.BBH(v, f, builder="sah").trace(o, d, robust=True)
    np.testing.assert_array_equal(got.hit, ref.hit)
    assert t_error(v, ref, got, got.hit).max() <= 1e-5


def test_issue_reproduction_ico_times_1e13():
    v, f = bbh.icosahedron()
    v = v * np.float32(1e13)
    o = np.array([[1e11, 2e11, -3e13]], np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit[0]
    for traversal in bbh.TRAVERSALS:
        fast = bbh.BBH(v, f, builder="sah").trace(o, d, traversal=traversal)
        assert fast.hit[0], traversal
        assert abs(fast.t[0] - ref.t[0]) <= 1e-5 * ref.t[0]
        assert fast.prim[0] == ref.prim[0]


@pytest.mark.parametrize("power", [-90, -40, 37, 95])
def test_power_of_two_scales_give_bitwise_scaled_results(power):
    """Scaling the mesh and the ray origins by 2^k scales every t by exactly 2^k and changes no
    decision: the tree's frame map is exact, so the arithmetic is the same."""
    v0, f = bbh.named_mesh("suzanne")
    o0, d = unit_rays(v0, 4000, seed=5)
    o0, d = o0.astype(np.float32), d.astype(np.float32)
    s = np.float32(2.0 ** power)
    a = bbh.BBH(v0, f, builder="sah").trace(o0, d)
    b = bbh.BBH(v0 * s, f, builder="sah").trace(o0 * s, d)
    assert a.hit.mean() > 0.3
    np.testing.assert_array_equal(a.prim, b.prim)
    np.testing.assert_array_equal(a.t[a.hit] * s, b.t[b.hit])
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.v, b.v)
    # Robust mode: the same classification; t may come from its double fallback at one scale
    # and from the float path at the other (the fallback's threshold is absolute), so it is
    # equal up to the float path's rounding of t (a few operations, a few ulp).
    a = bbh.BBH(v0, f, builder="sah").trace(o0, d, robust=True)
    b = bbh.BBH(v0 * s, f, builder="sah").trace(o0 * s, d, robust=True)
    np.testing.assert_array_equal(a.prim, b.prim)
    np.testing.assert_allclose(a.t[a.hit] * s, b.t[b.hit], rtol=1e-6, atol=0)


def test_node_table_is_in_world_space():
    v0, f = bbh.icosahedron()
    v = v0 * np.float32(1e20)
    nt = bbh.BBH(v, f).node_table()
    # The stored boxes are the triangles' boxes with each face one float step out (builder.h:
    # stored_box), in the frame; back in world space that is one step out of the mesh's box.
    np.testing.assert_array_equal(nt["lo"][0], np.nextafter(v.min(axis=0), np.float32(-np.inf)))
    np.testing.assert_array_equal(nt["hi"][0], np.nextafter(v.max(axis=0), np.float32(np.inf)))


def _scaled_scene(folder, scale: float):
    from pathlib import Path

    ply = Path(__file__).resolve().parents[1] / "scenes" / "assets" / "icosahedron.ply"
    p = folder / f"scaled_{scale:g}.xml"
    p.write_text(f'''<scene version="3.0.0">
<sensor type="perspective"><float name="fov" value="40"/>
<float name="near_clip" value="{0.01 * scale}"/><float name="far_clip" value="{100 * scale}"/>
<transform name="to_world"><lookat origin="{0.7 * scale}, {0.9 * scale}, {4 * scale}" target="0,0,0" up="0,1,0"/></transform>
<sampler type="independent"><integer name="sample_count" value="1"/></sampler>
<film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
<rfilter type="box"/></film></sensor>
<shape type="ply"><string name="filename" value="{ply}"/>
<transform name="to_world"><scale value="{scale}"/></transform></shape></scene>''')
    return p


# Beyond ~1e20 Mitsuba's own perspective camera produces NaN rays (its look-at transform
# overflows), so a render cannot go further; the core is tested to 1e30 above.
@pytest.mark.parametrize("scale", [1e-15, 1e13, 1e19])
def test_render_of_a_scaled_scene_is_the_scaled_render(tmp_path, scale):
    """`bbh render` of the icosahedron scaled by 1e13 wrote an empty image (exit 0). Now bbh_depth
    of the scene scaled by s sees the same pixels as at scale 1, at s times the depth; at scale
    1 it matches Mitsuba's own depth integrator. (Mitsuba's depth itself returns inf at 1e13.)"""
    from bbh.mitsuba.render import render_file

    unit = render_file(_scaled_scene(tmp_path, 1.0), integrator="bbh_depth").image[..., 0]
    native = render_file(_scaled_scene(tmp_path, 1.0), integrator="depth").image[..., 0]
    hit = native > 0
    assert hit.mean() > 0.1
    np.testing.assert_array_equal(unit > 0, hit)
    np.testing.assert_allclose(unit[hit], native[hit], rtol=1e-5)
    scaled = render_file(_scaled_scene(tmp_path, scale), integrator="bbh_depth").image[..., 0]
    np.testing.assert_array_equal(scaled > 0, hit)
    # Mitsuba's camera rays at another scale are not exact copies (its transforms round
    # differently): depths agree to ~6e-5 on this scene, not to float32 rounding.
    np.testing.assert_allclose(scaled[hit] / scale, unit[hit], rtol=1e-3)
