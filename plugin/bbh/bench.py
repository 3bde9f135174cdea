"""The reference article's benchmark: counts per ray for each mesh and traversal, plus
production-mode throughput (counters compiled out) on the very same rays."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from . import _core
from .core import BBH, traversal_id
from .meshes import ARTICLE_MESHES, named_mesh
from .rays import DEFAULT_RADIUS_SCALE, DEFAULT_SEED, article_sphere

# The article's tables (Stanford bunny, Blender Suzanne, icosahedron; 10M rays each).
ARTICLE_TRIANGLE_TESTS = {
    "bunny": {"baseline": 5.92, "cutoff": 3.77, "dirheur": 2.14},
    "suzanne": {"baseline": 7.20, "cutoff": 4.72, "dirheur": 2.90},
    "ico": {"baseline": 5.76, "cutoff": 3.87, "dirheur": 2.36},
}
ARTICLE_BOX_TESTS = {
    "bunny": {"baseline": 136.43, "cutoff": 94.84, "dirheur": 57.93},
    "suzanne": {"baseline": 91.00, "cutoff": 65.76, "dirheur": 45.22},
    "ico": {"baseline": 30.73, "cutoff": 23.42, "dirheur": 17.60},
}
ARTICLE_TRAVERSALS = ("baseline", "cutoff", "dirheur")
TRAVERSAL_LABELS = {"baseline": "Baseline", "cutoff": "+Early cutoff", "dirheur": "+Ray dir. heuristic",
                    "ordered": "Ordered (entry dist.)", "wide": "4-wide, ordered",
                    "wide8": "8-wide, ordered"}


@dataclass
class BenchResult:
    mesh: str
    builder: str
    leaf_size: int
    traversal: str
    rays: int
    hits: int
    triangle_tests: int
    box_tests: int
    counting_seconds: float
    production_seconds: float | None
    threads: int
    robust: bool = False
    node_count: int = 0
    depth: int = 0

    @property
    def hit_rate(self) -> float:
        return self.hits / max(self.rays, 1)

    @property
    def tri_per_ray(self) -> float:
        return self.triangle_tests / max(self.rays, 1)

    @property
    def box_per_ray(self) -> float:
        return self.box_tests / max(self.rays, 1)

    @property
    def mrays_per_s(self) -> float | None:
        if not self.production_seconds:
            return None
        return self.rays / self.production_seconds / 1e6

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(hit_rate=self.hit_rate, triangle_tests_per_ray=self.tri_per_ray,
                 box_tests_per_ray=self.box_per_ray, production_mrays_per_s=self.mrays_per_s,
                 counting_over_production=(self.counting_seconds / self.production_seconds
                                           if self.production_seconds else None))
        return d


def run_article_bench(bvh: BBH, mesh: str, traversal: str, rays: int, seed: int = DEFAULT_SEED,
                      radius_scale: float = DEFAULT_RADIUS_SCALE, threads: int = 0,
                      production: bool = True, robust: bool = False, progress=None) -> BenchResult:
    """Counting run, then (optionally) a production run on the same seeded rays.
    progress: optional callable(done, total) with the rays of both runs (total: 2 x rays with
    production), called about every 0.1 s; Ctrl-C stops either run between blocks of rays."""
    from .core import MAX_THREADS
    from .params import check_flag, check_int_range
    from .rays import MAX_RAYS, MAX_SEED

    production, robust = check_flag(production, "production"), check_flag(robust, "robust")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable(done, total) or None, got {progress!r}")
    rays = check_int_range(rays, "rays", 0, MAX_RAYS)
    seed = check_int_range(seed, "seed", 0, MAX_SEED)
    threads = check_int_range(threads, "threads", 0, MAX_THREADS)
    center, radius = article_sphere(bvh.vertices, radius_scale)
    args = (bvh._tree, int(rays), int(seed), *map(float, center), float(radius), traversal_id(traversal),
            False, robust)
    total = rays * (2 if production else 1)

    def run(counters: bool, offset: int) -> dict:
        report = None if progress is None else (lambda done, _n: progress(offset + done, total))
        result = _core.bench_article(*args, counters, int(threads), progress=report)
        if progress is not None:
            progress(offset + rays, total)
        return result

    counted = run(True, 0)
    prod = run(False, rays) if production else None
    if prod is not None and prod["hits"] != counted["hits"]:
        raise RuntimeError("production and counting runs disagree on hits: a traversal bug")
    return BenchResult(mesh, bvh.builder, bvh.leaf_size, traversal, counted["rays"], counted["hits"],
                       counted["tri_tests"], counted["box_tests"], counted["seconds"],
                       prod["seconds"] if prod else None, int(threads) or _hardware_threads(),
                       robust, bvh.node_count, bvh.depth)


def _hardware_threads() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def article_table(rays: int, builders=("median",), traversals=ARTICLE_TRAVERSALS, meshes=tuple(ARTICLE_MESHES),
                  leaf_size: int | None = None, seed: int = DEFAULT_SEED, threads: int = 0,
                  production: bool = False, progress=None) -> list[BenchResult]:
    """Every (mesh, builder, traversal) cell of the article's tables (progress: a tqdm-like bar,
    advanced by one per cell)."""
    from .params import check_flag

    production = check_flag(production, "production")
    results = []
    for mesh in meshes:
        v, f = named_mesh(mesh)
        for builder in builders:
            bvh = BBH(v, f, builder=builder, leaf_size=leaf_size)
            for traversal in traversals:
                results.append(run_article_bench(bvh, mesh, traversal, rays, seed, threads=threads,
                                                 production=production))
                if progress is not None:
                    progress.update(1)
    return results
