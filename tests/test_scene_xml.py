"""A scene file is read once (issue 26, item 6): one `render_file` call, one `bbh render`, one
`bbh diff` and one scene of `bbh validate` each parse every XML file of the scene (the scene and
its <include>s) once, through bbh.mitsuba.scene_xml.parse_xml, before Mitsuba's own parser.
Before, one render_file call parsed the scene four times (eight with two -D values and an
include), `bbh render` five, `bbh validate`'s check of one scene 48 times."""
from __future__ import annotations

import collections
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import bbh.mitsuba  # noqa: F401
import bbh.mitsuba.scene_xml as scene_xml
from bbh.mitsuba.render import render_file
from bbh.mitsuba.scene_xml import SceneFile, XmlFiles

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
ICO_PLY = SCENES_DIR / "assets" / "icosahedron.ply"

SENSOR = ('<sensor type="perspective"><transform name="to_world"><lookat origin="0,0,5" target="0,0,0" '
          'up="0,1,0"/></transform><sampler type="independent"><integer name="sample_count" value="$spp"/>'
          '</sampler><film type="hdrfilm"><integer name="width" value="$res"/><integer name="height" '
          'value="$res"/><rfilter type="box"/></film></sensor>')


@pytest.fixture
def parses(monkeypatch):
    """Counts the XML parses: bbh's own (parse_xml) by file name, and every ElementTree parse."""
    counts = {"bbh": collections.Counter(), "all": 0}
    real_bbh, real_et = scene_xml.parse_xml, ET.parse

    def counting_bbh(path):
        counts["bbh"][Path(path).name] += 1
        return real_bbh(path)

    def counting_et(source, *args, **kwargs):
        counts["all"] += 1
        return real_et(source, *args, **kwargs)

    monkeypatch.setattr(scene_xml, "parse_xml", counting_bbh)
    monkeypatch.setattr(ET, "parse", counting_et)
    return counts


@pytest.fixture
def included_scene(tmp_path):
    """A scene whose integrator and mesh sit in an included file, with $parameters."""
    (tmp_path / "part.xml").write_text(
        f'<scene version="3.0.0"><integrator type="path"><integer name="max_depth" value="$depth"/></integrator>'
        f'<shape type="ply" id="ico"><string name="filename" value="{ICO_PLY}"/></shape></scene>')
    scene = tmp_path / "scene.xml"
    scene.write_text(f'<scene version="3.0.0"><default name="spp" value="2"/><default name="res" value="8"/>'
                     f'<default name="depth" value="3"/>{SENSOR}<include filename="part.xml"/>'
                     '<emitter type="constant"/></scene>')
    return scene


def test_the_counter_sees_each_parse(parses):
    """The check can fail: two SceneFiles that do not share their files parse twice."""
    SceneFile(SCENES_DIR / "cbox.xml").root
    SceneFile(SCENES_DIR / "cbox.xml").root
    assert parses["bbh"] == {"cbox.xml": 2} and parses["all"] == 2


@pytest.mark.parametrize("kw", [{}, {"integrator": "bbh_path"}, {"accel": "mitsuba"}],
                         ids=["plugin route", "integrator route", "accel mitsuba"])
def test_render_file_parses_the_scene_once(parses, kw):
    r = render_file(SCENES_DIR / "cbox.xml", res=8, spp=1, **kw)
    assert r.image.shape[:2] == (8, 8)
    assert parses["bbh"] == {"cbox.xml": 1} and parses["all"] == 1


def test_render_file_parses_each_included_file_once(parses, included_scene):
    r = render_file(included_scene, spp=1, defines={"res": 8, "depth": 2})
    assert r.image.shape[:2] == (8, 8) and r.integrator == "path"
    assert parses["bbh"] == {"scene.xml": 1, "part.xml": 1} and parses["all"] == 2


def test_a_scene_file_passed_on_is_not_read_again(parses, included_scene):
    scene = SceneFile(included_scene)
    for defines in ({"spp": 1}, {"spp": 2}, None):
        render_file(scene, res=8, defines=defines)
    assert parses["bbh"] == {"scene.xml": 1, "part.xml": 1}


def test_bbh_render_parses_the_scene_once(parses, tmp_path, capsys):
    from bbh.cli import main

    assert main(["render", str(SCENES_DIR / "cbox.xml"), "--res", "8", "--spp", "1", "-o", str(tmp_path / "c.exr"),
                 "--json"]) == 0
    capsys.readouterr()
    assert parses["bbh"] == {"cbox.xml": 1} and parses["all"] == 1


def test_bbh_diff_parses_the_scene_once(parses, tmp_path, capsys):
    from bbh.cli import main

    main(["diff", str(SCENES_DIR / "icosahedron.xml"), "--res", "8", "--spp", "1", "--replicates", "2",
          "--random-rays", "64", "--out", str(tmp_path / "diff"), "--json"])
    capsys.readouterr()
    assert parses["bbh"] == {"icosahedron.xml": 1} and parses["all"] == 1


def test_a_validate_row_parses_each_file_once(parses, included_scene):
    from bbh.comparisons.validate.scene_check import Settings, check_scene

    row = check_scene(included_scene, "scene", None, Settings(spp=1, replicates=2))
    assert row["native"]["verdict"] == "reference" and row["bbh"]["verdict"] == "pass", row
    assert parses["bbh"] == {"scene.xml": 1, "part.xml": 1} and parses["all"] == 2


def test_a_validate_plan_reads_the_corpus_once(parses, included_scene, tmp_path):
    from bbh.comparisons.validate.run import plan
    from bbh.comparisons.validate.scene_check import Settings

    jobs, _, corpus = plan([tmp_path], Settings(spp=1))
    assert [j.name for j in jobs] == [f"{tmp_path.name}/scene.xml"]
    assert [str(p) for p, _ in corpus.skipped] == [str(tmp_path / "part.xml")]  # a fragment
    assert parses["bbh"] == {"scene.xml": 1, "part.xml": 1} and parses["all"] == 2


# ------------------------------------------------------------------ the object itself

def test_nothing_is_read_until_asked(parses, tmp_path):
    scene = SceneFile(tmp_path / "absent.xml", {"spp": 4})
    assert parses["all"] == 0 and scene.defines == {"spp": "4"}
    with pytest.raises(FileNotFoundError, match="scene file not found"):
        scene.check_exists()
    with pytest.raises(ValueError, match="is a directory"):
        SceneFile(tmp_path).check_exists()
    assert scene.inputs == {str((tmp_path / "absent.xml").resolve()): "the scene file itself"}


def test_a_parse_error_is_kept_and_raised_again(parses, tmp_path):
    (tmp_path / "bad.xml").write_text("<scene><oops></scene>")
    scene = SceneFile(tmp_path / "bad.xml")
    for _ in range(2):
        with pytest.raises(ValueError, match="not a Mitsuba XML scene"):
            scene.root
    assert scene.includes == [tmp_path / "bad.xml"]  # the file itself, nothing it includes
    assert parses["bbh"] == {"bad.xml": 1}


def test_what_the_scene_file_holds(included_scene):
    scene = SceneFile(included_scene, {"depth": 5})
    assert scene.values == {"spp": "2", "res": "8", "depth": "5"}
    assert scene.includes == [included_scene, included_scene.parent / "part.xml"]
    assert scene.uses_define("depth") and scene.uses_define("res") and not scene.uses_define("nothere")
    assert scene.integrator == (None, {})  # Mitsuba's top-level integrator only: this one is included
    own = SceneFile(SCENES_DIR / "cbox.xml")
    assert own.integrator[0] == "path" and own.carried_params("bbh_depth") == {}
    other = own.with_defines({"max_depth": "2"})
    assert other.xml is own.xml and other.defines == {"max_depth": "2"} and own.defines == {}
    assert SceneFile.of(own) is own and SceneFile.of(own, {}).defines == {}


def test_scene_files_share_what_they_read(parses, included_scene):
    xml = XmlFiles()
    a, b = SceneFile(included_scene, xml=xml), SceneFile(included_scene, xml=xml)
    assert a.includes == b.includes
    assert parses["bbh"] == {"scene.xml": 1, "part.xml": 1}
