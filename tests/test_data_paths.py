"""Scenes, meshes and the source checkout are found through bbh.data, not the source tree's
layout: project scenes as package data, the mesh folder from --mesh-dir / $BBH_MESH_DIR with an
error naming both, scenes copied elsewhere still rendering, git metadata optional."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

import bbh
from bbh import data


def test_project_scenes_are_package_data():
    names = {p.name for p in data.project_scenes()}
    assert {"cbox.xml", "bunny.xml", "envmap.xml"} <= names
    assert (data.scene_dir() / "assets" / "sky.exr").is_file()


def test_mesh_dir_follows_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.setenv(data.MESH_DIR_ENV, str(tmp_path))
    assert data.mesh_dir() == tmp_path
    with pytest.raises(FileNotFoundError) as e:
        bbh.named_mesh("bunny")
    assert data.MESH_OPTION in str(e.value) and data.MESH_DIR_ENV in str(e.value) and "bunny.ply" in str(e.value)
    monkeypatch.delenv(data.MESH_DIR_ENV)
    assert data.mesh_dir() == data.scene_dir() / "meshes"


def test_cli_mesh_dir_option_sets_the_folder(tmp_path, monkeypatch, capsys):
    from bbh.cli import main

    # main() sets the variable for the process (and its children): monkeypatch restores it after.
    monkeypatch.setenv(data.MESH_DIR_ENV, str(data.scene_dir() / "meshes"))
    code = main([data.MESH_OPTION, str(tmp_path), "bench", "--mesh", "bunny", "--rays", "100"])
    err = capsys.readouterr().err
    assert code == 2 and data.MESH_OPTION in err and data.MESH_DIR_ENV in err and str(tmp_path) in err
    assert data.mesh_dir() == tmp_path


@pytest.fixture
def copied_cbox(tmp_path):
    scene = tmp_path / "elsewhere" / "cbox.xml"
    scene.parent.mkdir()
    shutil.copy(data.scene_dir() / "cbox.xml", scene)
    return scene


def test_a_copied_scene_renders_with_meshes_from_a_folder_of_any_name(copied_cbox, tmp_path, monkeypatch):
    from bbh.mitsuba.render import render_file

    src = data.scene_dir() / "meshes" / "bunny.ply"
    if not src.is_file():
        pytest.skip("the project meshes are not in scenes/meshes (scripts/setup.sh copies them)")
    folder = tmp_path / "my_meshes"
    folder.mkdir()
    shutil.copy(src, folder / "bunny.ply")
    monkeypatch.setenv(data.MESH_DIR_ENV, str(folder))
    ours = render_file(copied_cbox, res=16, spp=2, integrator="bbh_depth")
    native = render_file(data.scene_dir() / "cbox.xml", res=16, spp=2, integrator="bbh_depth")
    assert np.isfinite(ours.image).all() and ours.image.max() > 0
    np.testing.assert_array_equal(ours.image, native.image)  # same scene, same mesh, same seed


def test_a_copied_scene_without_its_mesh_names_the_option_and_the_variable(copied_cbox, tmp_path, monkeypatch):
    from bbh.mitsuba.render import render_file

    monkeypatch.setenv(data.MESH_DIR_ENV, str(tmp_path / "empty"))
    with pytest.raises(FileNotFoundError) as e:
        render_file(copied_cbox, res=16, spp=1)
    msg = str(e.value)
    assert "meshes/bunny.ply" in msg and data.MESH_OPTION in msg and data.MESH_DIR_ENV in msg


def test_git_metadata_is_optional_outside_a_checkout(monkeypatch):
    from bbh.comparisons.report import machine, settings

    monkeypatch.setattr(machine, "source_root", lambda: None)
    monkeypatch.setattr(settings, "source_root", lambda: None)
    assert machine.git_revision() is None
    assert settings.default_gpu_json() is None
    assert machine.header([])["git"] is None
