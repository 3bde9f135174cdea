"""`load_scene`: a scene file checked, then loaded through Mitsuba's parser (scene_load).

Checked first, with errors that name the cause where Mitsuba's would hide it: the path, the
XML root, -D values the scene never reads, missing or broken mesh files. Mitsuba's file resolver
gets the mesh folder and the project scenes at its end.
"""
from __future__ import annotations

from pathlib import Path

from ..data import mesh_dir, missing_mesh_message, scene_dir
from ..mesh_files import check_obj, check_ply
from ..params import check_flag
from .scene_files import MESH_PREFIX, find_scene_file, resolve_params
from .scene_load import load_scene_edited
from .scene_parts import scene_pieces
from .scene_xml import SceneFile
from .variants import use_variant


def load_scene(path, variant="llvm_ad_rgb", defines=None, res=None, spp=None, bbh_shapes=None,
               for_integrators=True, keep_builtin=False, search_paths=(), group_meshes=True):
    """Loads an XML scene (Mitsuba's own errors pass through unchanged). path: a file or a
    scene_xml.SceneFile (its parsed files reused). res: film width (height keeps the aspect
    ratio) or (width, height); spp: the sampler's count; bbh_shapes: None keeps Mitsuba's
    meshes, a dict of bbh shape parameters wraps every mesh in a bbh shape.
    for_integrators: the scene is for the bbh_* integrators (which refuse instances and media).
    search_paths: more folders for Mitsuba's file resolver (after the scene's own folder), such as
    the `common/` folder of Mitsuba's render-test scenes. group_meshes: the bbh shapes of the
    scene are traced through one group BBH (scene_load.group_wrappers)."""
    for_integrators = check_flag(for_integrators, "for_integrators")
    group_meshes = check_flag(group_meshes, "group_meshes")
    keep_builtin = check_flag(keep_builtin, "keep_builtin")
    scene_file = SceneFile.of(path, defines)
    scene_file.check_exists()
    scene_file.root  # noqa: B018 - refuses what is not a Mitsuba scene
    for name in scene_file.defines:
        if not scene_file.uses_define(name):
            raise ValueError(f"-D {name}: the scene uses no parameter ${name}")
    search_paths = [Path(f) for f in search_paths or ()]
    check_meshes_exist(scene_file, search_paths)
    path = scene_file.path
    mi = use_variant(variant, batch=for_integrators)
    _add_search_paths(mi)
    scene, edits = load_scene_edited(mi, path, variant, scene_file.defines, res=res, spp=spp, bbh_shapes=bbh_shapes,
                                     keep_builtin=keep_builtin, search_paths=search_paths, group_meshes=group_meshes)
    if not scene.sensors():
        raise ValueError(f"{path}: the scene has no <sensor> (a camera is needed to render it)")
    if for_integrators:
        try:
            scene_pieces(scene)  # refuses instancing, media and curves here, before mi.render wraps the error
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    return mi, scene, edits


def check_meshes_exist(scene: SceneFile, search_paths=()) -> None:
    """Names a missing mesh file before Mitsuba's loader does (with a hint where meshes come from).
    The scene's own <path> folders and search_paths are looked in too, as Mitsuba's resolver does."""
    path, root, values = scene.path, scene.root, scene.values
    folders = [path.parent / resolve_params(p.get("value", ""), values) for p in root.findall("path")]
    folders += list(search_paths)
    for shape in root.iter("shape"):
        for s in shape.findall("string"):
            if s.get("name") == "filename":
                rel = resolve_params(s.get("value", ""), values)
                f = find_scene_file(path, rel, folders)
                if f is None:
                    f = path.parent / rel
                    hint = ""
                    if Path(rel).parts[:1] == (MESH_PREFIX,):
                        hint = f" (nor {mesh_dir() / Path(*Path(rel).parts[1:])}): " + \
                            missing_mesh_message(Path(rel).name)
                    raise FileNotFoundError(f"{path}: shape '{shape.get('id', shape.get('type'))}' refers to "
                                            f"missing mesh file {f}{hint}")
                # Mitsuba's own errors for these files hide the cause (its "invalid PLY header"
                # quotes the file's bytes, which are not UTF-8, and is lost on the way to Python;
                # a PLY without faces fails in a Dr.Jit kernel): checked here instead.
                check = {"ply": check_ply, "obj": check_obj}.get(resolve_params(shape.get("type", ""), values))
                if check is not None:
                    try:
                        check(f)
                    except ValueError as e:
                        raise ValueError(f"{path}: shape '{shape.get('id', shape.get('type'))}': {e}") from None


def _mesh_root() -> Path:
    """A folder holding meshes/ = the mesh folder (a link in a temporary folder where the mesh
    folder has another name), for Mitsuba's file resolver."""
    folder = mesh_dir().resolve()
    if folder.name == MESH_PREFIX:
        return folder.parent
    import hashlib
    import tempfile

    root = Path(tempfile.gettempdir()) / f"bbh-mesh-root-{hashlib.sha1(str(folder).encode()).hexdigest()[:12]}"
    link = root / MESH_PREFIX
    if not (link.is_symlink() and link.resolve() == folder):
        root.mkdir(parents=True, exist_ok=True)
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(folder, target_is_directory=True)
    return root


_ADDED_PATHS: set = set()  # the folders _add_search_paths put into Mitsuba's file resolver


def _add_search_paths(mi) -> None:
    """Puts the mesh folder's root and the project scenes' folder at the end of Mitsuba's file
    resolver (after the scene's own folder, which load_file puts first); folders added for an
    earlier mesh folder are taken out, so the current one wins."""
    fr = mi.file_resolver()
    wanted = list(dict.fromkeys(str(f) for f in (_mesh_root(), scene_dir()) if f.is_dir()))
    entries = [str(fr[i]) for i in range(len(fr))]
    if [e for e in entries if e in _ADDED_PATHS] == wanted and entries[-len(wanted):] == wanted:
        return
    keep = [e for e in entries if e not in _ADDED_PATHS]
    fr.clear()
    for e in keep + wanted:
        fr.append(e)
    _ADDED_PATHS.update(wanted)
