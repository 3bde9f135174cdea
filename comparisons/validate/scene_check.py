"""One scene through both tracers: the unit of work of `bbh validate`.

The scene is rendered twice with its own integrator, through `render_file`'s shape-plugin route:
over Mitsuba's own meshes (accel='mitsuba', the native render) and with every mesh swapped for a
`bbh` shape (the bbh render), at the same seed, each after a discarded 1-spp warm-up render (so
that neither time includes compiling kernels: with Dr.Jit's kernel cache cold, as after a change
to the plugin, compilation took 1-4 s per render). Then:
- a scene in Mitsuba's render-test layout (comparisons/render_tests.py) gets Mitsuba's own verdict
  for each render against its reference, at Mitsuba's sample budget (or the one given);
- any other scene gets the bbh render tested against the native one, as `bbh diff` does
  (scene_diff.compare_tracers: same-seed agreement, else a Welch test in expectation); the native
  render is the reference there and has no verdict of its own.

`check_scene` takes and returns plain data (dicts, bytes), so it runs the same in this process or
on a Dask worker on another machine; it never raises for a scene's own failure: errors become
verdicts with their reason.
"""
from __future__ import annotations

import io
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..render_tests import (SAMPLE_BUDGET, error_image, moment_mean_xyz, read_reference_xyz, render_test,
                            render_test_case, rgb_channels, spp_for, split_scene_name, xyz_to_rgb)

# Verdicts, best first; a bbh verdict below the native one fails `bbh validate`.
PASS, FAIL, ERROR = "pass", "fail", "error"
REFERENCE = "reference"      # the native render where it is the reference of a pairwise test
UNTESTED = "untested"        # nothing to test against (the native render failed in a pairwise test)
SKIPPED = "skipped"
RANK = {PASS: 2, FAIL: 1, ERROR: 0}
LAYOUT_REFERENCE, LAYOUT_PAIRWISE = "render test", "pairwise"
# Mitsuba's test also renders, in its JIT variants, scenes of one integrator with others
# (test_renders.py's INTEGRATOR_MAPPING); `--integrators mitsuba` adds those rows.
MITSUBA_EXTRA_INTEGRATORS = {"direct": ("direct_projective",), "path": ("prb", "prb_projective"),
                             "volpath": ("volpathmis", "prbvolpath")}
ERROR_CHARS = 600            # an error's reason is cut to this length in rows


@dataclass(frozen=True)
class Settings:
    variant: str = "llvm_ad_rgb"
    spp: int | None = None             # fixed samples per pixel (else the budget over the pixels)
    spp_budget: int = SAMPLE_BUDGET    # samples per image
    seed: int = 0
    replicates: int = 4                # per side, for a pairwise test in expectation
    traversal: str | None = None       # the bbh shapes' (None: the default)
    builder: str | None = None
    warmup: bool = True                # a discarded 1-spp render per side first: times exclude compiling

    def to_dict(self) -> dict:
        return asdict(self)


def worse(native: str, bbh: str) -> bool:
    """Whether the bbh verdict is worse than the native one."""
    if native == REFERENCE:
        return bbh != PASS
    if native in RANK and bbh in RANK:
        return RANK[bbh] < RANK[native]
    return False


def describe_error(exc: BaseException) -> str:
    """One line. Dr.Jit wraps an error raised inside a render in one that only says '(see
    above)': then the innermost exception's message is the reason."""
    chain = [exc]
    while True:
        e = chain[-1]
        nxt = e.__cause__ or (None if e.__suppress_context__ else e.__context__)
        if nxt is None or nxt in chain:
            break
        chain.append(nxt)
    one = lambda e: f"{type(e).__name__}: {' '.join(str(e).split()) or type(e).__name__}"
    if len(chain) > 1 and "see above" in str(exc):
        msg = f"{one(chain[-1])} (in: {one(exc)})"
    else:
        msg = one(exc)
    return msg if len(msg) <= ERROR_CHARS else msg[:ERROR_CHARS - 3] + "..."


def png_bytes(rgb: np.ndarray) -> bytes:
    import matplotlib.image as mpimg

    from bbh.mitsuba.image_files import tonemap_srgb

    buf = io.BytesIO()
    mpimg.imsave(buf, tonemap_srgb(rgb), format="png")
    return buf.getvalue()


def film_size(scene: Path, variant: str, defines: dict, search_paths) -> tuple[int, int]:
    """(width, height) of the scene's first film, read from Mitsuba's parser (nothing is built)."""
    from bbh.mitsuba.variants import use_variant

    mi = use_variant(variant, batch=False)
    previous = mi.file_resolver()
    resolver = mi.FileResolver(previous)
    resolver.prepend(str(Path(scene).resolve().parent))
    for f in search_paths:
        resolver.append(str(Path(f).resolve()))
    mi.set_file_resolver(resolver)
    try:
        state = mi.parser.parse_file(mi.parser.ParserConfig(variant), str(scene), **defines)
    finally:
        mi.set_file_resolver(previous)
    for node in state.nodes:
        if node.type == mi.ObjectType.Film:
            return int(node.props.get("width", 768)), int(node.props.get("height", 576))
    return 768, 576  # Mitsuba's default film


def common_folder(scene: Path) -> Path | None:
    """The shared `common/` folder of Mitsuba's test data (textures, meshes several scenes use):
    `../../common` of the scene's folder, or one level further up (where the scene folder sits in
    tests/scenes/<group>/, as in Mitsuba's resources/data)."""
    here = Path(scene).resolve().parent
    for up in (2, 3):
        if len(here.parents) >= up and (here.parents[up - 1] / "common").is_dir():
            return here.parents[up - 1] / "common"
    return None


def scene_defines(scene, integrator: str | None, spp: int) -> dict:
    """Mitsuba's test's parameters (integrator, spp), those the scene (a path or a
    bbh.mitsuba.scene_xml.SceneFile) reads."""
    from bbh.mitsuba.scene_xml import SceneFile

    scene = SceneFile.of(scene)
    out = {}
    if integrator is not None and scene.uses_define("integrator"):
        out["integrator"] = integrator
    if scene.uses_define("spp"):
        out["spp"] = str(spp)
    return out


def plan_rows(scene: Path, variant: str, integrators: str = "own") -> list[str | None]:
    """The integrators one scene is rendered with: its own (None: the scene's own, not in the
    test layout), plus with integrators='mitsuba' the ones Mitsuba's JIT test adds."""
    case = render_test_case(scene, variant)
    parts = split_scene_name(scene)
    own = case.integrator if case is not None else (parts[1] if parts else None)
    rows = [case.integrator if case is not None else None]
    if integrators == "mitsuba" and own in MITSUBA_EXTRA_INTEGRATORS and case is not None:
        rows += list(MITSUBA_EXTRA_INTEGRATORS[own])
    return rows


def _render(scene, settings: Settings, accel, spp, seed, defines, search_paths):
    from bbh.mitsuba.render import render_file

    return render_file(scene, spp=spp, variant=settings.variant, accel=accel, seed=seed, defines=defines,
                       traversal=settings.traversal if accel == "bbh" else None,
                       builder=settings.builder if accel == "bbh" else None, search_paths=search_paths)


def check_scene(scene, name: str, integrator: str | None, settings: Settings, search_paths=None) -> dict:
    """One row of `bbh validate` (JSON) plus its pictures (PNG bytes under 'images')."""
    from bbh.mitsuba.scene_xml import SceneFile

    scene_file = SceneFile(scene)  # read once, by every render of the row
    scene = scene_file.path
    if search_paths is None:
        common = common_folder(scene)
        search_paths = [common] if common is not None else []
    row = {"scene": name, "file": str(scene), "integrator": integrator, "host": socket.gethostname(),
           "layout": None, "meshes_wrapped": None, "spp": None, "pixels": None, "ratio": None,
           "native": {"verdict": ERROR, "seconds": None}, "bbh": {"verdict": ERROR, "seconds": None},
           "worse": False, "images": {}}
    start = time.perf_counter()
    try:
        _check(scene_file, integrator, settings, search_paths, row)
    except Exception as e:  # noqa: BLE001 - a scene's failure is its row's verdict, the corpus goes on
        for side in ("native", "bbh"):
            if row[side]["verdict"] in (ERROR, None) and "error" not in row[side]:
                row[side].update(verdict=ERROR, error=describe_error(e))
    n, b = row["native"], row["bbh"]
    if n.get("seconds") and b.get("seconds"):
        row["ratio"] = b["seconds"] / n["seconds"]  # both renders ran in this task, on this host
    row["worse"] = worse(n["verdict"], b["verdict"])
    row["task_seconds"] = time.perf_counter() - start
    return row


def _check(scene, integrator, settings, search_paths, row) -> None:
    """scene: the row's bbh.mitsuba.scene_xml.SceneFile."""
    case = render_test_case(scene.path, settings.variant)
    row["layout"] = LAYOUT_REFERENCE if case is not None else LAYOUT_PAIRWISE
    if case is not None and "emissive" in case.reference.name and integrator == "volpathmis":
        # As Mitsuba's test: volpathmis has no emitter sampling inside media.
        for side in ("native", "bbh"):
            row[side] = {"verdict": SKIPPED, "seconds": None,
                         "reason": "emissive media with volpathmis (skipped by Mitsuba's test too)"}
        return
    defines = scene_defines(scene, integrator, 1)
    w, h = film_size(scene.path, settings.variant, defines, search_paths)
    if case is not None:
        ref, ref_var = read_reference_xyz(case)
        h, w = ref.shape[:2]  # Mitsuba's test sizes the budget by the reference
    spp = settings.spp or spp_for(w * h, settings.spp_budget)
    row["spp"], row["pixels"] = spp, w * h
    defines = scene_defines(scene, integrator, spp)
    renders = {}
    for side, accel in (("native", "mitsuba"), ("bbh", "bbh")):
        try:
            if settings.warmup:  # compiles the kernels (Dr.Jit caches them), so the timed render excludes that
                _render(scene, settings, accel, 1, settings.seed, scene_defines(scene, integrator, 1), search_paths)
            r = _render(scene, settings, accel, spp, settings.seed, defines, search_paths)
        except Exception as e:  # noqa: BLE001
            row[side] = {"verdict": ERROR, "seconds": None, "error": describe_error(e)}
            continue
        renders[side] = r
        row[side] = {"verdict": None, "seconds": r.seconds}
        row["images"][side] = png_bytes(rgb_channels(r.image, r.channels))
        if accel == "bbh":
            row["meshes_wrapped"] = r.meshes_wrapped
    if row["integrator"] is None and renders:
        row["integrator"] = next(iter(renders.values())).integrator
    if case is not None:
        row["images"]["reference"] = png_bytes(xyz_to_rgb(ref))
        for side, r in renders.items():
            t = render_test(moment_mean_xyz(r.image, r.channels), spp, ref, ref_var)
            success = t.pop("success")
            row[side].update(verdict=PASS if t["passed"] else FAIL, stats=t)
            if not t["passed"]:
                row["images"][f"{side}_error"] = png_bytes(error_image(rgb_channels(r.image, r.channels), success))
        return
    _pairwise(scene, settings, spp, defines, search_paths, renders, row)


def _pairwise(scene, settings, spp, defines, search_paths, renders, row) -> None:
    from ..scene_diff import compare_tracers

    if "native" not in renders:
        if "bbh" in renders:
            row["bbh"]["verdict"] = UNTESTED
            row["bbh"]["reason"] = "the native render failed: nothing to test against"
        return
    row["native"]["verdict"] = REFERENCE
    if "bbh" not in renders:
        return
    a, b = renders["bbh"], renders["native"]
    render = lambda accel, seed: _render(scene, settings, accel, spp, seed, defines, search_paths).image
    stats = compare_tracers(a.image, b.image, render, settings.seed, settings.replicates)
    passed = all(s["passed"] for s in stats.values())
    row["bbh"].update(verdict=PASS if passed else FAIL, stats=stats)
    if not passed:
        diff = np.abs(rgb_channels(a.image, a.channels) - rgb_channels(b.image, b.channels))
        row["images"]["bbh_error"] = png_bytes(diff / max(float(diff.max()), 1e-30))
