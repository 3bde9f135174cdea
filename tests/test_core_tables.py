"""Facts defined once (issue 26, item 7): the traversal names, the builders' default leaf
sizes and the bbh shape's parameters are tables of the compiled core (bbh._core), which the
Python side and the Mitsuba plugin both read; the report's section names are the report's."""
from __future__ import annotations

from pathlib import Path

import pytest

import bbh
import bbh.mitsuba  # noqa: F401  (makes the plugin loadable)
import mitsuba as mi
from bbh import _core
from bbh.core import DEFAULT_LEAF_SIZE
from bbh.mitsuba.scene_load import BBH_SHAPE_PARAMS
from bbh.names import TRAVERSALS, traversal_id

SUZANNE = str(Path(__file__).resolve().parents[1] / "scenes" / "meshes" / "suzanne.obj")


def _shape(**props):
    mi.set_variant("llvm_ad_rgb")
    return mi.load_dict({"type": "bbh", "filename": SUZANNE, **props})


def _nodes(shape) -> int:
    line = next(l for l in str(shape).splitlines() if "nodes =" in l)
    return int(line.split("nodes =")[1].split(",")[0])


def test_traversal_names_are_the_cores():
    assert tuple(TRAVERSALS) == _core.traversal_names == ("baseline", "cutoff", "dirheur", "ordered", "wide", "wide8")
    assert [traversal_id(n) for n in TRAVERSALS] == list(range(len(TRAVERSALS)))  # the core's Traversal values
    with pytest.raises(RuntimeError, match="traversal must be one of " + ", ".join(_core.traversal_names) + "; got"):
        _shape(traversal="sideways")
    for name in TRAVERSALS:  # the plugin takes every name of the table
        assert f'traversal = "{name}"' in str(_shape(traversal=name))


def test_default_leaf_sizes_are_the_cores():
    assert DEFAULT_LEAF_SIZE == _core.default_leaf_size == {"median": 1, "sah": 8, "sbvh": 8}
    v, f = bbh.icosahedron()
    for builder, leaf in DEFAULT_LEAF_SIZE.items():
        assert bbh.BBH(v, f, builder=builder).leaf_size == leaf
        # The plugin's default (no leaf_size) builds the tree the Python default names, and
        # another leaf size another tree (so the comparison can fail).
        default = _nodes(_shape(builder=builder, traversal="ordered"))
        assert default == _nodes(_shape(builder=builder, traversal="ordered", leaf_size=leaf))
        assert default != _nodes(_shape(builder=builder, traversal="ordered", leaf_size=leaf + 3))


def test_the_plugin_reads_every_shape_parameter_of_the_table():
    assert BBH_SHAPE_PARAMS == _core.bbh_shape_params
    assert BBH_SHAPE_PARAMS == ("builder", "traversal", "leaf_size", "robust", "counters", "rebuild_threshold")
    wrong = {str: 3, int: "x", bool: "x", float: "x"}
    kinds = {"builder": str, "traversal": str, "leaf_size": int, "robust": bool, "counters": bool,
             "rebuild_threshold": float}
    for name in BBH_SHAPE_PARAMS:  # read, as its type: a value of another type is refused by name
        with pytest.raises(RuntimeError, match=f'property "{name}" has the wrong type'):
            _shape(**{name: wrong[kinds[name]]})
    with pytest.raises(RuntimeError, match="unreferenced property"):  # a name not in the table is not read
        _shape(leaves=4)
    with pytest.raises(RuntimeError, match="bbh shape: leaf_size must be between 1 and 1024, got 0"):
        _shape(leaf_size=0)
    s = _shape(builder="median", traversal="wide", robust=True, counters=True, rebuild_threshold=2.0, leaf_size=2)
    assert 'builder = "median", traversal = "wide", robust = true' in str(s)


def test_the_cli_lists_the_reports_sections(capsys):
    from bbh.cli import build_parser, main
    from bbh.comparisons.report.sections import SECTION_IDS

    help_text = " ".join(build_parser()._subparsers._group_actions[0].choices["report"].format_help().split())
    assert "comma-separated subset of: " + ", ".join(SECTION_IDS) + " (default: all)" in help_text
    assert main(["report", "--sections", ",", "--out", "/nonexistent/never-written"]) == 2
    assert f"(expected some of: {', '.join(SECTION_IDS)})" in capsys.readouterr().err
