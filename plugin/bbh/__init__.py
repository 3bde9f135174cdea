"""mitsuba-bbh: a bounding-box-hierarchy ray tracer for Mitsuba 3 (C++ core, CPU and CUDA).

Layers, each importing only the ones before it (tests/test_layering.py checks this):
the core (bbh.BBH, trace, brute_force, meshes, rays; bbh.cuda; bbh.arrays, bbh.names, bbh.data)
-> the Mitsuba integration (bbh.mitsuba) -> peers and experiments (bbh.comparisons) -> the report
(bbh.comparisons.report) -> the command line (bbh.cli). `import bbh` loads the core only.
"""
from ._llvm import configure_llvm

configure_llvm()  # before anything imports drjit

from . import cuda  # noqa: E402  (bbh.cuda.available() without an extra import)
from .core import BBH, Hits, TRAVERSALS, BUILDERS, brute_force  # noqa: E402
from .meshes import load_mesh, icosahedron, named_mesh  # noqa: E402
from .rays import article_rays  # noqa: E402

__all__ = ["BBH", "Hits", "TRAVERSALS", "BUILDERS", "brute_force", "load_mesh", "icosahedron",
           "named_mesh", "article_rays"]
__version__ = "0.1.0"
