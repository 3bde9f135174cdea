"""The plugin benchmark's profiling mode (--profile): one tracer's renders only, so that a
profiler's samples belong to it."""
from __future__ import annotations

import json

import pytest

from bbh.comparisons import plugin_benchmark


def test_profile_renders_one_tracer(capsys):
    (scene,) = plugin_benchmark.parse_scenes("icosahedron")
    small = plugin_benchmark.BenchScene(scene.name, 16, 4, scene.xml)
    for kind in ("mesh", "bbh"):
        out = plugin_benchmark.profile((small,), kind, 1)
        assert out["tracer"] == kind and out["median_seconds"]["icosahedron"] > 0
    assert plugin_benchmark.main(["--profile", "bbh", "--scenes", "icosahedron", "--repeats", "1", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["tracer"] == "bbh" and set(printed["median_seconds"]) == {"icosahedron"}


def test_profile_refuses_an_unknown_tracer():
    with pytest.raises(SystemExit):
        plugin_benchmark.main(["--profile", "embree", "--scenes", "icosahedron"])


@pytest.mark.parametrize("name", ["bunny_direct", "many_meshes", "icosahedron"])
def test_the_builder_reaches_every_bbh_shape(tmp_path, name):
    import mitsuba as mi

    (scene,) = plugin_benchmark.parse_scenes(name)
    small = plugin_benchmark.BenchScene(scene.name, 16, 4, scene.xml, scene.integrator)
    mi.set_variant("llvm_ad_rgb")
    s = plugin_benchmark.load(mi, small, "bbh", tmp_path, builder="sbvh")
    from bbh.mitsuba.scene_load import group_traces

    # every shape that traces: the bbh shapes, and a group unless it left its members to trace themselves
    shapes = [str(sh) for sh in s.shapes() if sh.class_name() == "BBHShape" or group_traces(sh)]
    assert shapes and all('builder = "sbvh"' in text for text in shapes)


def test_an_unknown_builder_is_refused():
    with pytest.raises(SystemExit):
        plugin_benchmark.main(["--builder", "kdtree", "--scenes", "icosahedron"])


@pytest.mark.parametrize("name, routed", [("bunny_direct", True), ("icosahedron", True), ("instancing", False)])
def test_scenes_of_bbh_shapes_alone_take_the_scene_route(tmp_path, name, routed):
    """The scenes whose every shape is a bbh shape are traced past Embree (scene_route.h);
    the instancing scene keeps Embree, whose top level joins its instances."""
    import mitsuba as mi

    (scene,) = plugin_benchmark.parse_scenes(name)
    small = plugin_benchmark.BenchScene(scene.name, 16, 4, scene.xml, scene.integrator)
    mi.set_variant("llvm_ad_rgb")
    from bbh.mitsuba.scene_load import takes_scene_route

    assert takes_scene_route(plugin_benchmark.load(mi, small, "bbh", tmp_path)) == routed
