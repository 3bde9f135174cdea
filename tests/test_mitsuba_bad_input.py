"""Bad scenes and settings give clear errors naming the file, shape or plugin."""
from __future__ import annotations

from pathlib import Path

import pytest

import bbh.mitsuba  # noqa: F401
import mitsuba as mi

from bbh.cli import main
from bbh.mitsuba.render import render_file

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SENSOR = """<sensor type="perspective"><transform name="to_world"><lookat origin="0,0,5" target="0,0,0" up="0,1,0"/>
</transform><film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film></sensor>"""


def write(tmp_path, body: str, name="scene.xml") -> Path:
    p = tmp_path / name
    p.write_text(f'<scene version="3.0.0">{SENSOR}{body}</scene>')
    return p


def test_missing_mesh_file_names_it(tmp_path):
    p = write(tmp_path, '<shape type="ply" id="rabbit"><string name="filename" value="meshes/nope.ply"/></shape>')
    with pytest.raises(FileNotFoundError, match="rabbit.*nope.ply"):
        render_file(p, spp=1)


def test_xml_error_names_the_file(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text('<scene version="3.0.0"><shape type="sphere">')
    with pytest.raises(ValueError, match="broken.xml.*XML error"):
        render_file(p, spp=1)


def test_scalar_variant_refused_by_the_bbh_integrators_only():
    with pytest.raises(ValueError, match="scalar"):
        render_file(SCENES_DIR / "icosahedron.xml", variant="scalar_rgb", spp=1, integrator="bbh_path")
    r = render_file(SCENES_DIR / "icosahedron.xml", variant="scalar_rgb", spp=1, res=8)  # shape-plugin route
    assert r.parts["mesh BBH"].startswith("used") and r.image.shape == (8, 8, 3)


INSTANCES = ('<shape type="shapegroup" id="grp"><shape type="sphere"/></shape>'
             '<shape type="instance" id="inst"><ref id="grp"/></shape>')
MEDIUM = '<shape type="sphere" id="fog"><medium type="homogeneous" name="interior"/></shape>'


def test_instances_refused_by_the_bbh_integrators_naming_the_shape(tmp_path):
    p = write(tmp_path, INSTANCES)
    with pytest.raises(ValueError, match="Instance 'inst'.*instancing"):
        render_file(p, spp=1, integrator="bbh_path")
    assert render_file(p, spp=1).image.shape == (8, 8, 3)  # Mitsuba's own integrator: fine


def test_media_refused_by_the_bbh_integrators_naming_the_shape(tmp_path):
    p = write(tmp_path, MEDIUM + '<integrator type="volpath"/>')
    with pytest.raises(ValueError, match="fog.*media"):
        render_file(p, spp=1, integrator="bbh_path")
    assert render_file(p, spp=1).integrator == "volpath"


def test_mitsuba_errors_pass_through(tmp_path):
    p = write(tmp_path, '<shape type="no_such_shape"/>')
    with pytest.raises(RuntimeError, match="no_such_shape"):
        render_file(p, spp=1)


def test_unknown_names_refused():
    with pytest.raises(ValueError, match="traversal"):
        render_file(SCENES_DIR / "icosahedron.xml", traversal="sideways", spp=1, res=8)
    with pytest.raises(ValueError, match="accel"):
        render_file(SCENES_DIR / "icosahedron.xml", accel="optix", spp=1, res=8)


def test_cli_reports_errors_with_exit_code(tmp_path, capsys):
    assert main(["render", str(tmp_path / "absent.xml")]) == 2
    assert "absent.xml" in capsys.readouterr().err


def test_cli_render_writes_exr_and_png(tmp_path, capsys):
    out = tmp_path / "ico.exr"
    assert main(["render", str(SCENES_DIR / "icosahedron.xml"), "--res", "16", "--spp", "2", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert "render time" in text and "mesh BBH" in text and "shadow rays" in text and "shape plugin" in text
    assert mi.Bitmap(str(out)).channel_count() == 3


@pytest.mark.parametrize("member", [False, True])
def test_a_mesh_of_2_24_triangles_is_refused_naming_the_limit(member):
    # A hit carries its triangle as a float (traced_shape.h), exact below 2^24: one more and
    # neighbouring triangles would be confused silently. A group's member is checked when it
    # loads, since its own BBH may be built later, inside Embree's callbacks.
    import numpy as np

    mi.set_variant("llvm_ad_rgb")
    n = 1 << 24
    mesh = mi.Mesh("big", vertex_count=3, face_count=n)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float([0, 0, 0, 1, 0, 0, 0, 1, 0])
    params["faces"] = mi.UInt32(np.tile(np.array([0, 1, 2], np.uint32), n))
    params.update()
    with pytest.raises(Exception, match="16777216 triangles, more than one bbh shape traces"):
        mi.load_dict({"type": "bbh", "mesh": mesh, "group_member": member})


def test_an_unknown_grouping_is_refused_naming_the_choices():
    mi.set_variant("llvm_ad_rgb")
    member = {"type": "bbh", "group_member": True, "mesh": {"type": "rectangle"}}
    with pytest.raises(Exception, match='grouping must be "always" or "auto", got "sometimes"'):
        mi.load_dict({"type": "scene", "a": member,
                      "g": {"type": "bbh", "grouping": "sometimes", "m": {"type": "ref", "id": "a"}}})
