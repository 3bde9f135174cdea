"""Where the project's files are, installed or not: the project scenes (package data
``bbh/scenes``; in an editable install the checkout's ``scenes/``), the mesh folder, and the
source checkout when running from one.

Third-party meshes (the bunny, Suzanne) are not shipped: the mesh folder is ``$BBH_MESH_DIR``
(the CLI's ``bbh --meshes DIR`` sets it), else the ``meshes/`` folder beside the project scenes,
which is the checkout's ``scenes/meshes`` when running from the source tree.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

MESH_DIR_ENV = "BBH_MESH_DIR"
MESH_OPTION = "--mesh-dir"  # global: `bbh --mesh-dir DIR <command>` (bench has its own --meshes NAMES)


def scene_dir() -> Path:
    """The folder of the project scenes (scenes/*.xml and their small assets)."""
    return Path(str(resources.files("bbh").joinpath("scenes")))


def project_scenes() -> list[Path]:
    return sorted(scene_dir().glob("*.xml"))


def mesh_dir() -> Path:
    """Where named meshes and the scenes' meshes/ files live: $BBH_MESH_DIR, else scenes/meshes."""
    env = os.environ.get(MESH_DIR_ENV)
    if env:
        return Path(env)
    return scene_dir() / "meshes"


def missing_mesh_message(filename: str) -> str:
    """How to point bbh at the mesh folder, naming both the CLI option and the variable."""
    return (f"{filename} is not in the mesh folder {mesh_dir()}: give the folder holding it with "
            f"`bbh {MESH_OPTION} DIR ...` or the environment variable {MESH_DIR_ENV}=DIR (in a checkout: "
            f"cp ../shared/meshes/* scenes/meshes/; the meshes' origins are in scenes/meshes/README.md)")


def source_root() -> Path | None:
    """The source checkout this package runs from (an editable install), or None (a wheel)."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "comparisons").is_dir() and (root / "plugin").is_dir():
        return root
    return None
