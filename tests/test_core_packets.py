"""The 8-wide traversal's packet path (wide8_packet.h: coherent groups of eight rays, and every
group on a tree of a few nodes) returns bitwise the hits of the one-ray path, which the
counting mode and the scalar ISA always take."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh.core import interval_packets, isa, set_interval_packets, set_isa, supported_isas
from bbh.rays import pixel_sample_rays, two_light_shadow_rays
from helpers import MESHES, mesh_arrays, mesh_rays, plane_t
from test_core_agreement import assert_same_closest_hits


def camera_rays(v: np.ndarray, width: int = 160, height: int = 120, seed: int = 5):
    """A pinhole camera's rays toward the mesh, row by row: neighbours share a direction
    octant, so groups of eight take the packet path. Some rows are jittered so that packets
    also straddle octants and part ways."""
    lo, hi = v.min(axis=0), v.max(axis=0)
    c, e = 0.5 * (lo + hi), float((hi - lo).max())
    x, y = np.meshgrid((np.arange(width) + 0.5) / width - 0.5, (np.arange(height) + 0.5) / height - 0.5)
    d = np.stack([x.ravel(), y.ravel(), np.full(x.size, -1.5)], axis=1)
    rng = np.random.default_rng(seed)
    d[::7] += rng.normal(scale=0.3, size=d[::7].shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(c + np.array([0.0, 0.0, 2.0 * e]), d.shape)
    return np.ascontiguousarray(o, np.float32), d.astype(np.float32)


def assert_bitwise(a: bbh.Hits, b: bbh.Hits, label: str) -> None:
    for field in ("prim", "t", "u", "v"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{label}: {field}")


@pytest.fixture
def restore_isa():
    before = isa()
    yield
    set_isa(before)


@pytest.mark.parametrize("mesh", MESHES)
def test_packets_match_the_one_ray_path(mesh, restore_isa):
    v, f = mesh_arrays(mesh)
    o, d = camera_rays(v)
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = bvh.trace(o, d, traversal="wide8", counters=True)  # counting mode: never packets
    assert one_ray.hit.mean() > 0.2, "the camera must see the mesh"
    for name in supported_isas():
        set_isa(name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8"), one_ray, f"{mesh}/{name}")


@pytest.mark.parametrize("mesh", MESHES)
def test_packets_agree_with_brute_force(mesh):
    v, f = mesh_arrays(mesh)
    o, d = camera_rays(v)
    hits = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    assert_same_closest_hits(hits, bbh.brute_force(v, f, o, d), mesh)


def test_small_trees_take_packets_for_any_rays(restore_isa):
    """The icosahedron's tree is one node: the article's incoherent rays go as packets too."""
    v, f = mesh_arrays("ico")
    o, d = mesh_rays("ico")
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = bvh.trace(o, d, traversal="wide8", counters=True)
    for name in supported_isas():
        set_isa(name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8"), one_ray, name)


@pytest.mark.parametrize("mesh", ["suzanne", "ico"])
def test_inactive_and_invalid_lanes_inside_packets(mesh):
    v, f = mesh_arrays(mesh)
    o, d = camera_rays(v)
    n = len(o)
    lane = np.arange(n)
    active = (lane % 8 != 3) & (lane % 13 != 0)
    d = d.copy()
    d[lane % 11 == 5] = np.nan  # invalid rays inside otherwise coherent packets
    tmax = np.where(lane % 17 == 2, np.float32(0.5), np.float32(np.inf)).astype(np.float32)
    bvh = bbh.BBH(v, f, builder="sah")
    got = bvh.trace(o, d, traversal="wide8", active=active, tmax=tmax)
    ref = bvh.trace(o, d, traversal="wide8", active=active, tmax=tmax, counters=True)
    assert_bitwise(got, ref, mesh)
    assert np.all(got.prim[~active] == -1) and np.all(np.isinf(got.t[~active]))
    assert np.all(got.prim[lane % 11 == 5] == -1)


def test_ties_go_to_the_lower_triangle_index():
    """Two coincident copies of a triangle: every 8-wide path reports the lower index, as the
    brute-force reference does, whichever leaf it reaches first."""
    v, f = mesh_arrays("suzanne")
    f2 = np.concatenate([f, f[::-1]])  # each triangle twice, the copies in reverse order
    o, d = camera_rays(v, 64, 48)
    bvh = bbh.BBH(v, f2, builder="sah")
    ref = bbh.brute_force(v, f2, o, d)
    for counters in (False, True):
        got = bvh.trace(o, d, traversal="wide8", counters=counters)
        hit = got.hit & ref.hit
        assert hit.mean() > 0.1
        np.testing.assert_array_equal(got.prim[hit], ref.prim[hit])
        assert np.all(got.prim[hit] < len(f))


@pytest.mark.parametrize("mesh", MESHES)
def test_any_hit_packets_find_a_hit_exactly_when_there_is_one(mesh, restore_isa):
    """Shadow rays as packets: a ray leaves its packet at its first hit, so the hit it reports
    may differ from the one-ray walk's, but whether it hits may not; the hit is a real one."""
    v, f = mesh_arrays(mesh)
    o, d = camera_rays(v)
    if mesh == "ico":  # a one-node tree: the incoherent rays take packets too
        oa, da = mesh_rays(mesh)
        o, d = np.concatenate([o, oa]), np.concatenate([d, da])
    bvh = bbh.BBH(v, f, builder="sah")
    closest = bvh.trace(o, d, traversal="wide8")
    for name in supported_isas():
        set_isa(name)
        anyh = bvh.trace(o, d, traversal="wide8", any_hit=True)
        np.testing.assert_array_equal(anyh.hit, closest.hit, err_msg=name)
        assert np.all(anyh.t[anyh.hit] >= closest.t[anyh.hit]), name
        # the reported triangle really is hit at the reported t: the barycentrics lie in it and
        # t is the float64 distance to its plane (fast mode refines t so), within rounding
        k = anyh.hit
        u, w = anyh.u[k], anyh.v[k]
        assert np.all((u >= 0) & (w >= 0) & (u + w <= 1)), name
        exact = plane_t(v, f, anyh.prim[k], o[k], d[k])
        np.testing.assert_array_less(np.abs(anyh.t[k] - exact), np.spacing(np.float32(exact)) + 1e-300,
                                     err_msg=name)


@pytest.mark.parametrize("mesh", ["bunny", "suzanne"])
@pytest.mark.parametrize("any_hit", [False, True])
def test_interleaved_walks_match_the_one_ray_path(mesh, any_hit, restore_isa):
    """On trees that outgrow the caches (the bunny's) fast-mode rays of incoherent groups are
    traced two at a time, a walk that ends taking the next queued ray, the walks paused across
    the coherent groups between (wide8_walks.h; Suzanne's rays go one by one): each ray must
    still get bitwise its one-ray hit, with lanes off, odd batch sizes and group tails, and in
    batches of one group, whose rays walk one by one."""
    v, f = mesh_arrays(mesh)
    oa, da = bbh.article_rays(v, 3001, seed=11)
    parts = [(oa[:1203], da[:1203]), (oa[1203:], da[1203:])]
    if not any_hit:  # coherent groups between the incoherent ones (their any-hit may differ)
        oc, dc = camera_rays(v, 40, 20)
        parts.insert(1, (oc, dc))
    o = np.concatenate([p[0] for p in parts])
    d = np.concatenate([p[1] for p in parts])
    active = np.random.default_rng(2).random(len(o)) > 0.15
    bvh = bbh.BBH(v, f, builder="sah")
    # counting mode: one ray at a time, never packets or interleaved walks
    one_ray = bvh.trace(o, d, traversal="wide8", counters=True, any_hit=any_hit, active=active)
    assert one_ray.hit.mean() > 0.4
    for name in supported_isas():
        set_isa(name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8", any_hit=any_hit, active=active), one_ray, f"{mesh}/{name}")
        tail = bvh.trace(o[:13], d[:13], traversal="wide8", any_hit=any_hit)  # one group and a tail
        assert_bitwise(tail, bvh.trace(o[:13], d[:13], traversal="wide8", counters=True, any_hit=any_hit), name)
        # Batches of one group at most (the plugin's Embree packets) walk their rays one by one.
        # (A few rays left on in one direction octant go as a packet, whose any hit may be
        # another triangle: there only whether a ray hits must agree.)
        for size in (8, 5):
            chunks = [bvh.trace(o[i:i + size], d[i:i + size], traversal="wide8", any_hit=any_hit,
                                active=active[i:i + size]) for i in range(0, 400, size)]
            for field in ("hit",) if any_hit else ("prim", "t", "u", "v"):
                np.testing.assert_array_equal(np.concatenate([getattr(c, field) for c in chunks]),
                                              getattr(one_ray, field)[:400], err_msg=f"{mesh}/{name}/{size}: {field}")


@pytest.mark.parametrize("mesh", ["suzanne", "bunny"])
def test_fused_and_unfused_slab_tests_agree_on_every_path(mesh, restore_isa):
    """Fast mode's 8-wide slab test is one fused multiply-subtract per plane, except for rays
    whose o * inv overflows in the tree's frame (exact zero direction components: inv = 2^126),
    which keep (plane - o) * inv (Box8Ray::fused). Groups mixing both kinds, coherent (packets
    blending the two per lane) and not (one-ray walks), must give bitwise the one-ray walk's hits
    on every ISA, and brute force's."""
    v, f = mesh_arrays(mesh)
    lo, hi = v.min(axis=0), v.max(axis=0)
    rng = np.random.default_rng(4)
    n = 4096
    o = np.empty((n, 3), np.float32)
    o[:, :2] = lo[:2] + rng.random((n, 2)) * (hi[:2] - lo[:2])
    o[:, 2] = hi[2] + 0.5 * (hi[2] - lo[2])
    d = np.zeros((n, 3), np.float32)
    d[:, 2] = -1.0
    tilted = np.arange(n) % 2 == 1  # every other ray: no zero component (fused)
    d[tilted, :2] = rng.normal(scale=0.05, size=(int(tilted.sum()), 2))
    d[n // 2:] = np.where(tilted[n // 2:, None], rng.normal(size=(n // 2, 3)), d[n // 2:])  # incoherent half
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = bvh.trace(o, d, traversal="wide8", counters=True)
    assert one_ray.hit[~tilted].mean() > 0.2 and one_ray.hit[tilted].mean() > 0.1
    for name in supported_isas():
        set_isa(name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8"), one_ray, f"{mesh}/{name}")
    assert_same_closest_hits(one_ray, bbh.brute_force(v, f, o, d), mesh)


def test_turning_packets_off_gives_the_same_hits():
    from bbh.core import packets, set_packets
    from bbh.rays import camera_rays as pinhole

    v, f = mesh_arrays("bunny")
    o, d = pinhole(v, 96, 64)
    bvh = bbh.BBH(v, f, builder="sah")
    assert packets()
    on = bvh.trace(o, d, traversal="wide8")
    before = set_packets(False)
    try:
        assert before is True and not packets()
        off = bvh.trace(o, d, traversal="wide8")
    finally:
        set_packets(True)
    assert on.hit.mean() > 0.2
    assert_bitwise(on, off, "packets off")


def test_packets_can_be_turned_off_from_the_environment():
    import subprocess
    import sys

    code = "import bbh.core as c; print(c.packets())"
    out = subprocess.run([sys.executable, "-c", code], env={**__import__("os").environ, "BBH_PACKETS": "0"},
                         capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def _robust_one_ray(bvh: bbh.BBH, o: np.ndarray, d: np.ndarray, any_hit: bool = False) -> bbh.Hits:
    """The robust one-ray walk's hits: packets off for the call."""
    from bbh.core import set_packets

    before = set_packets(False)
    try:
        return bvh.trace(o, d, traversal="wide8", robust=True, any_hit=any_hit)
    finally:
        set_packets(before)


@pytest.mark.parametrize("mesh", MESHES)
@pytest.mark.parametrize("any_hit", [False, True])
def test_robust_packets_match_the_robust_one_ray_path(mesh, any_hit, restore_isa):
    """Robust mode's packets (the watertight test across eight rays, pairs it cannot decide in
    double, the conservative slab test) decide every ray-triangle pair as the robust one-ray
    walk does: with packets off (and in counting mode, which never takes them) the hits are
    the same. Camera rays (coherent: packets on every mesh) and, on the one-node icosahedron,
    the article's rays, plus rays along the axes (zero direction components)."""
    v, f = mesh_arrays(mesh)
    o, d = camera_rays(v)
    if mesh == "ico":
        oa, da = mesh_rays(mesh)
        axis = np.zeros((48, 3), np.float32)
        axis[np.arange(48), np.arange(48) % 3] = np.where(np.arange(48) % 2, 1.0, -1.0)
        oc = v.mean(axis=0) - 3.0 * axis * float(np.ptp(v, axis=0).max()) + 0.01 * np.arange(48)[:, None] % 0.07
        o, d = np.concatenate([o, oa, oc.astype(np.float32)]), np.concatenate([d, da, axis])
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = _robust_one_ray(bvh, o, d, any_hit)
    assert one_ray.hit.mean() > 0.2
    for name in supported_isas():
        set_isa(name)
        got = bvh.trace(o, d, traversal="wide8", robust=True, any_hit=any_hit)
        if any_hit:  # which hit a shadow ray reports depends on the order; whether it hits does not
            np.testing.assert_array_equal(got.hit, one_ray.hit, err_msg=f"{mesh}/{name}")
        else:
            assert_bitwise(got, one_ray, f"{mesh}/{name}/robust")


def _vertex_and_edge_rays(v: np.ndarray, f: np.ndarray, seed: int = 11):
    """Rays from random points around the mesh aimed exactly at its vertices and at the
    midpoints of its edges: the pairs that the float part of the watertight test cannot
    decide (they go to its double fallback), and the shared edges a leak would slip through."""
    rng = np.random.default_rng(seed)
    targets = np.concatenate([v, 0.5 * (v[f[:, 0]] + v[f[:, 1]]), 0.5 * (v[f[:, 1]] + v[f[:, 2]])])
    targets = np.repeat(targets, 4, axis=0)
    c, r = v.mean(axis=0), float(np.ptp(v, axis=0).max())
    o = c + 2.0 * r * rng.normal(size=targets.shape)
    d = targets - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o.astype(np.float32), d.astype(np.float32)


def _small_meshes():
    """Trees of a few nodes, which robust mode traces as packets with each leaf's vertices and
    edges shared (bbh/shared_leaf.h): the icosahedron (one group for the whole tree), a once
    subdivided icosphere (42 vertices: a group per leaf), and the icosahedron with a repeated
    vertex, a collinear triangle and a duplicated face (degenerate and coincident triangles)."""
    import trimesh

    v, f = mesh_arrays("ico")
    sphere = trimesh.creation.icosphere(subdivisions=1)
    v_deg = np.concatenate([v, [0.5 * (v[0] + v[1])]]).astype(np.float32)
    f_deg = np.concatenate([f, [[0, 0, 1], [0, 1, len(v)], f[3]]]).astype(np.int32)
    return {"ico": (v, f), "icosphere80": (sphere.vertices.astype(np.float32), sphere.faces.astype(np.int32)),
            "ico_degenerate": (v_deg, f_deg)}


@pytest.mark.parametrize("name", ["ico", "icosphere80", "ico_degenerate"])
def test_robust_packets_with_shared_vertices_match_the_one_ray_path(name, restore_isa):
    """The shared-vertex leaf test shears each vertex and evaluates each edge once for all the
    triangles that use it; each pair must still be decided and rounded bitwise as the
    triangle-by-triangle test decides it, undecided pairs (rays through vertices and edges)
    and degenerate triangles included."""
    v, f = _small_meshes()[name]
    oa, da = bbh.rays.article_rays(v, 4000)
    ov, dv = _vertex_and_edge_rays(v, f)
    o, d = np.concatenate([oa, ov]), np.concatenate([da, dv])
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = _robust_one_ray(bvh, o, d)
    assert one_ray.hit.mean() > 0.5
    for isa_name in supported_isas():
        set_isa(isa_name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8", robust=True), one_ray, f"{name}/{isa_name}")


# Issue 24: far from the world's origin the fused slab planes (plane * inv - o * inv) carried the
# rounding of o * inv, eps |o| |inv|, and culled boxes the rays enter; packets, visiting in
# another order than one-ray walks, then reported other (farther) triangles. The bunny moved by
# 1e5: a ray of a packet reported triangle 9761 at t = 1.13538 where float64 and the one-ray walk
# find 55364 at t = 1.12498. Fused planes are now only for origins within a few extents of the
# world's origin (bbh/frame.h: kFusedOriginExtents).
OFFSETS = (0.0, 1e3, 1e4, 1e5, 1e6, 1e7)


def offset_mesh(mesh: str, offset: float, min_steps: float = 2.0**6):
    """The mesh translated by `offset` on every axis, scaled up where float32 would leave fewer
    than min_steps representable values across it (the bunny at 1e7 would collapse to a point)."""
    v, f = mesh_arrays(mesh)
    v = v.astype(np.float64)
    extent = float(np.ptp(v, axis=0).max())
    scale = max(1.0, offset * 2.0**-23 * min_steps / extent)
    return ((v - v.mean(axis=0)) * scale + offset).astype(np.float32), f


def shared_origin_groups(v: np.ndarray, groups: int, seed: int):
    """Groups of eight rays from one shared origin near the mesh (0.9 to 1.6 extents from its
    centre: off its surface) at random points of its box, the directions of a group in one
    octant: the packets of the issue."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)
    c, e = 0.5 * (lo + hi), float((hi - lo).max())
    u = rng.normal(size=(groups, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    o = np.repeat(c + u * e * rng.uniform(0.9, 1.6, (groups, 1)), 8, axis=0)
    d = c + rng.uniform(-0.5, 0.5, (8 * groups, 3)) * (hi - lo) - o
    d = np.abs(d) * np.sign(d[::8]).repeat(8, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o.astype(np.float32), d.astype(np.float32)


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("mesh", MESHES)
def test_packets_match_the_one_ray_path_on_offset_meshes(mesh, offset, restore_isa):
    v, f = offset_mesh(mesh, offset)
    oc, dc = camera_rays(v, 96, 64)
    og, dg = shared_origin_groups(v, 400, seed=int(offset) % 97)
    o, d = np.concatenate([oc, og]), np.concatenate([dc, dg])
    bvh = bbh.BBH(v, f, builder="sah")
    for robust in (False, True):
        one_ray = bvh.trace(o, d, traversal="wide8", counters=True, robust=robust)  # never packets
        assert one_ray.hit.mean() > 0.2, "the rays must see the mesh"
        for name in supported_isas():
            set_isa(name)
            assert_bitwise(bvh.trace(o, d, traversal="wide8", robust=robust), one_ray,
                           f"{mesh} at {offset:g}, {name}, robust={robust}")


@pytest.mark.parametrize("offset", [1e3, 1e5, 1e7])
@pytest.mark.parametrize("mesh", ["suzanne", "ico"])
def test_offset_packets_agree_with_float64(mesh, offset):
    """Against the float64 reference: hit or miss the same but for rays within rounding of an
    edge, and no hit farther than float64's nearest (the issue's symptom)."""
    from test_scale_invariance import check_against_reference

    v, f = offset_mesh(mesh, offset)
    o, d = shared_origin_groups(v, 600, seed=3)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    got = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    check_against_reference(v, f, d, ref, got, f"{mesh} at {offset:g}")
    both = got.hit & ref.hit
    assert np.all(got.t[both] <= ref.t[both] * (1 + 1e-6)), "a packet reported a farther hit than float64's"


def test_issue_bunny_moved_by_1e5_eight_rays_from_one_origin(restore_isa):
    """The issue's case itself: the bunny translated by 1e5 on every axis (as float32 holds it,
    coordinates 1/128 apart), eight rays per shared origin."""
    v, f = mesh_arrays("bunny")
    v = (v.astype(np.float64) + 1e5).astype(np.float32)
    o, d = shared_origin_groups(v, 1000, seed=0)
    bvh = bbh.BBH(v, f, builder="sah")
    one_ray = bvh.trace(o, d, traversal="wide8", counters=True)
    for name in supported_isas():
        set_isa(name)
        assert_bitwise(bvh.trace(o, d, traversal="wide8"), one_ray, name)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    both = one_ray.hit & ref.hit
    assert both.mean() > 0.4
    assert np.all(one_ray.t[both] <= ref.t[both] * (1 + 1e-6)), "a hit farther than float64's nearest"
    assert (one_ray.hit != ref.hit).mean() < 0.01


@pytest.mark.parametrize("offset", [0.0, 1e3])
@pytest.mark.parametrize("mesh", MESHES)
def test_coherent_groups_match_the_one_ray_path(mesh, offset, restore_isa):
    """Packets of one pixel's samples, and of shadow rays from their hits toward one of two
    lights picked per ray (a packet splits into coherent groups, each traced by the interval
    test of wide8_frustum.h, the rest one by one): closest hits bitwise the one-ray walk's,
    any-hit queries hit exactly where it hits, on the mesh and on a copy far from the origin."""
    v, f = mesh_arrays(mesh)
    v = (v + np.float32(offset)).astype(np.float32)
    o, d = pixel_sample_rays(v, 48, 40)
    bvh = bbh.BBH(v, f, builder="sah")
    camera = bvh.trace(o, d, traversal="wide8", counters=True)
    assert camera.hit.mean() > 0.2, "the camera must see the mesh"
    hit = camera.prim >= 0
    so, sd, smax = two_light_shadow_rays(v, o[hit] + d[hit] * (camera.t[hit, None] * np.float32(0.9999)))
    shadow_closest = bvh.trace(so, sd, tmax=smax, traversal="wide8", counters=True)
    shadow_any = bvh.trace(so, sd, tmax=smax, traversal="wide8", any_hit=True, counters=True)
    assert 0.05 < shadow_any.hit.mean() < 0.95, "some shadow rays must be blocked, others not"
    try:
        for name in supported_isas():
            set_isa(name)
            for interval in (True, False):  # the interval test, or the packet traversal
                set_interval_packets(interval)
                label = f"{mesh}+{offset}/{name}/interval={interval}"
                assert_bitwise(bvh.trace(o, d, traversal="wide8"), camera, label + " camera")
                assert_bitwise(bvh.trace(so, sd, tmax=smax, traversal="wide8"), shadow_closest, label + " shadow")
                np.testing.assert_array_equal(bvh.trace(so, sd, tmax=smax, traversal="wide8", any_hit=True).hit,
                                              shadow_any.hit, err_msg=label + " occlusion")
    finally:
        set_interval_packets(True)


def test_interval_packets_switch():
    assert interval_packets() is True
    assert set_interval_packets(False) is True and interval_packets() is False
    assert set_interval_packets(True) is False and interval_packets() is True
    with pytest.raises((TypeError, ValueError)):
        set_interval_packets("no")


def test_packet_benchmark_restores_the_switches():
    """The packet benchmark's three modes over its four ray sets, on a small run: a row per set
    and query, and the packet and interval switches as they were."""
    from bbh.comparisons import packet_benchmark

    set_interval_packets(True)
    rows = packet_benchmark.run(rays=4000, repeats=1, meshes=("ico",))
    assert [(r["rays"], r["query"]) for r in rows] == [
        (s, q) for s in ("article", "camera", "pixel samples", "shadows") for q in ("closest", "any hit")]
    assert all(r["packets_mrays_per_s"] > 0 and r["packet_traversal_mrays_per_s"] > 0 and r["one_ray_mrays_per_s"] > 0
               for r in rows)
    assert bbh.core.packets() and interval_packets()


def _stiff_rays(v: np.ndarray, n: int, seed: int):
    """Rays toward the mesh with the inputs that ray_to_frame sorts out: zero, subnormal and huge
    direction components, NaN and inf, far origins (fast mode's robust fallback), tmax 0, tiny,
    near the hits and inf."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(0), v.max(0)
    target = lo + rng.random((n, 3)) * (hi - lo)
    o = target + rng.normal(size=(n, 3)) * float(np.abs(hi - lo).max())
    d = target - o
    kind = np.arange(n) % 9
    d[kind == 1, rng.integers(0, 3)] = 0.0  # a zero component
    d[kind == 2] *= 1e-39  # subnormal components
    d[kind == 3] *= 1e30
    d[kind == 4, 0] = np.nan
    o[kind == 5, 1] = np.inf
    o[kind == 6] += 1e30  # outside the region fast mode serves
    tmax = np.full(n, np.inf)
    tmax[kind == 7] = 0.0  # Mitsuba's way of masking a lane
    tmax[kind == 8] = np.linalg.norm(d[kind == 8], axis=1) * 0.999  # ends near the hits
    tmax[(kind == 0) & (np.arange(n) % 2 == 0)] = 1e-3
    d[np.all(d == 0, axis=1)] = (0.0, 0.0, 1.0)
    return o.astype(np.float32), d.astype(np.float32), tmax.astype(np.float32)


@pytest.mark.parametrize("robust", [False, True])
@pytest.mark.parametrize("any_hit", [False, True])
def test_sparse_packets_enter_the_frame_as_the_one_ray_path(robust, any_hit, restore_isa):
    """Groups of eight with one or two lanes on (Embree's sparse packets), and batches ending in one
    or two rays, take the one-ray path with its own SSE entry into the tree's frame: bitwise the
    counting mode's hits (the scalar ray_to_frame) on stiff inputs, on every ISA."""
    v, f = mesh_arrays("bunny")
    n = 8 * 600 + 2  # the last two rays: a batch's tail of two
    o, d, tmax = _stiff_rays(v, n, seed=19)
    lane = np.arange(n)
    group = lane // 8
    active = (lane % 8 == group % 8) | ((group % 3 == 0) & (lane % 8 == (group + 5) % 8)) | (lane >= n - 2)
    bvh = bbh.BBH(v, f, builder="sah")
    ref = bvh.trace(o, d, traversal="wide8", tmax=tmax, active=active, any_hit=any_hit, robust=robust, counters=True)
    assert ref.hit.sum() > 50, "some of the valid rays must hit"
    for name in supported_isas():
        set_isa(name)
        got = bvh.trace(o, d, traversal="wide8", tmax=tmax, active=active, any_hit=any_hit, robust=robust)
        assert_bitwise(got, ref, f"{name} robust={robust} any_hit={any_hit}")
        tail = bvh.trace(o[-9:], d[-9:], traversal="wide8", tmax=tmax[-9:], any_hit=any_hit, robust=robust)
        tail_ref = bvh.trace(o[-9:], d[-9:], traversal="wide8", tmax=tmax[-9:], any_hit=any_hit, robust=robust,
                             counters=True)
        assert_bitwise(tail, tail_ref, f"{name} tail")
