"""`bbh validate`'s run: the corpus's scenes as tasks (one per scene and integrator: both renders
and their verdicts), run by bbh.comparisons.engine (in this process, a LocalCluster or a Dask
cluster), merged in the corpus's order, written into the output folder after every finished task
(so an interrupted run leaves a valid, partial summary.json).
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass

from ..engine.cache import TaskCache, task_key
from ..engine.runner import Task, run_tasks
from . import outputs
from .corpus import find_scenes
from ..engine.files import bundle, code_fingerprint, content_hash, unpack
from .deps import path_folders, scene_dependencies
from .scene_check import ERROR, Settings, check_scene, common_folder, plan_rows, worse
from ..render_tests import render_test_case


@dataclass
class Job:
    scene: str            # path on the machine that plans the run
    name: str             # display name (unique)
    integrator: str | None
    settings: dict
    search_paths: list
    data: dict | None = None   # the scene's files as a bundle (--ship-data)


def run_job(job: Job) -> dict:
    """The task: one row. With a bundle the scene's files are unpacked into a scratch folder."""
    settings = Settings(**job.settings)
    if job.data is None:
        row = check_scene(job.scene, job.name, job.integrator, settings, search_paths=job.search_paths)
        row["inputs"] = "path"
        return row
    with tempfile.TemporaryDirectory(prefix="bbh-validate-") as tmp:
        scene, *search = unpack(job.data, tmp)[:1 + len(job.search_paths)]
        row = check_scene(scene, job.name, job.integrator, settings, search_paths=search)
    row["file"], row["inputs"] = job.scene, "shipped"  # rendered from the bundle's copy
    return row


def failed_row(job: Job, reason: str) -> dict:
    """The row of a task that never returned one (its worker crashed, or it raised)."""
    side = {"verdict": ERROR, "seconds": None, "error": reason}
    return {"scene": job.name, "file": job.scene, "integrator": job.integrator, "host": None, "layout": None,
            "meshes_wrapped": None, "spp": None, "pixels": None, "ratio": None, "native": dict(side),
            "bbh": dict(side), "worse": worse(ERROR, ERROR), "images": {}}


def plan(paths, settings: Settings, integrators: str = "own", ship_data: bool = False):
    """(jobs, their cache keys, the corpus)."""
    corpus = find_scenes(paths)
    jobs, keys = [], []
    for scene, name in corpus.scenes:
        common = common_folder(scene)
        search = [str(common)] if common is not None else []
        case = render_test_case(scene, settings.variant)
        scene_file = corpus.files[scene]  # as find_scenes read it
        deps = scene_dependencies(scene_file, search_paths=search,
                                  extra=(case.reference, case.variance) if case is not None else ())
        digest = content_hash(deps)
        for integ in plan_rows(scene, settings.variant, integrators):
            job = Job(str(scene), name, integ, settings.to_dict(), search,
                      bundle(deps, [scene, *search, *path_folders(scene_file)]) if ship_data else None)
            jobs.append(job)
            keys.append(task_key({"files": digest, "name": name, "integrator": integ, "settings": settings.to_dict(),
                                  "code": code_fingerprint()}))
    return jobs, keys, corpus


def validate(paths, out, settings: Settings, *, integrators: str = "own", meta: dict | None = None,
             scheduler: str | None = None, workers: int | None = None, ship_data: bool = False,
             fresh: bool = False, force: bool = False, progress: bool = True, log=None) -> dict:
    """Runs the corpus and writes the output folder; returns summary.json's content."""
    from bbh.outdir import claim_output_dir, mark_output_dir, owned_files

    jobs, keys, corpus = plan(paths, settings, integrators, ship_data)
    out = claim_output_dir(out, outputs.MARKER, "bbh validate", force=force)
    skipped = corpus.to_dict()["skipped"]
    rows: list = [None] * len(jobs)
    engine = {"engine": "in-process" if scheduler is None and workers is None else "dask",
              "scheduler": scheduler, "workers": workers, "ship_data": ship_data}
    written: set[str] = set(owned_files(out, outputs.MARKER) or [])

    def snapshot(complete: bool, stats=None) -> dict:
        done = [r for r in rows if r is not None]
        eng = dict(engine, **(stats.to_dict() if stats is not None else {}))
        return outputs.summary(done, skipped, settings.to_dict(), meta or {}, complete, eng, len(jobs))

    def on_result(i, row, cached):
        files = outputs.write_images(out, row)
        written.update(files.values())
        rows[i] = dict(outputs.public_row(row, files), cached=bool(cached))
        outputs.write_summary(out, snapshot(False))
        written.add(outputs.SUMMARY)

    tasks = [Task(k, f"{j.name} ({j.integrator or 'own'})", run_job, (j,)) for j, k in zip(jobs, keys)]
    cache = TaskCache(out)
    stats = run_tasks(tasks, on_result, lambda t, why: failed_row(t.args[0], why), scheduler=scheduler,
                      workers=workers, cache=cache, fresh=fresh, progress=progress, desc="validate", log=log)
    data = snapshot(not stats.interrupted and all(r is not None for r in rows), stats)
    written.update(outputs.write_all(out, data))
    written.update(cache.files())
    mark_output_dir(out, outputs.MARKER, "bbh validate", sorted(written))
    return data
