"""Every instruction-set path (scalar as on the GPU, the default build, AVX2, AVX-512) agrees
with brute force and with the others bitwise, counters included; the ISA can be forced."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import bbh
from bbh.core import isa, isa_compiler, set_isa, supported_isas
from helpers import mesh_arrays, mesh_rays, reference_hits
from test_core_agreement import assert_same_closest_hits

ISAS = supported_isas()


@pytest.fixture
def restore_isa():
    before = isa()
    yield
    set_isa(before)


def test_this_machine_runs_the_8_wide_paths():
    assert {"scalar", "default"} <= set(ISAS)
    if "avx512" in ISAS:
        assert "avx2" in ISAS  # AVX-512 machines run the AVX2 path too (forced, in the tests below)
    assert isa() == ISAS[-1] or "BBH_ISA" in os.environ


def test_each_isa_names_its_compiler(restore_isa):
    """The AVX units build with clang++ where one is installed (cmake/simd_compiler.cmake), the
    others with the project's compiler; every unit says which built it."""
    for name in ISAS:
        set_isa(name)
        compiler = isa_compiler()
        assert compiler.split()[0] in ("gcc", "clang") and len(compiler.split()) >= 2, compiler
        if name in ("avx2", "avx512") and shutil.which("clang++"):
            assert compiler.startswith("clang "), f"{name} built by {compiler}, though clang++ is installed"


@pytest.mark.parametrize("name", ISAS)
@pytest.mark.parametrize("builder", bbh.BUILDERS)
def test_each_isa_matches_brute_force(mesh_name, builder, name, restore_isa):
    v, f = mesh_arrays(mesh_name)
    o, d = mesh_rays(mesh_name)
    bvh = bbh.BBH(v, f, builder=builder)
    set_isa(name)
    traversals = ["wide", "wide8"]
    if name == "scalar" and mesh_name != "bunny":  # every traversal in the GPU's scalar code
        traversals = list(bbh.TRAVERSALS)
    for t in traversals:
        assert_same_closest_hits(bvh.trace(o, d, traversal=t), reference_hits(mesh_name),
                                 f"{mesh_name}/{builder}/{t}/{name}")


@pytest.mark.parametrize("robust", [False, True])
@pytest.mark.parametrize("any_hit", [False, True])
def test_isas_agree_bitwise_with_counters(mesh_name, robust, any_hit, restore_isa):
    v, f = mesh_arrays(mesh_name)
    o, d = mesh_rays(mesh_name)
    bvh = bbh.BBH(v, f, builder="sah")
    results = {}
    for name in ISAS:
        set_isa(name)
        results[name] = bvh.trace(o, d, traversal="wide8", counters=True, robust=robust, any_hit=any_hit)
    ref = results["scalar"]
    for name, h in results.items():
        np.testing.assert_array_equal(h.prim, ref.prim, err_msg=name)
        np.testing.assert_array_equal(h.t, ref.t, err_msg=name)
        np.testing.assert_array_equal(h.u, ref.u, err_msg=name)
        np.testing.assert_array_equal(h.box_tests, ref.box_tests, err_msg=name)
        np.testing.assert_array_equal(h.tri_tests, ref.tri_tests, err_msg=name)
    if robust and not any_hit:
        assert_same_closest_hits(ref, reference_hits(mesh_name, robust=True), f"{mesh_name}/robust")


def test_set_isa_rejects_unknown_names(restore_isa):
    with pytest.raises(ValueError, match="unknown ISA"):
        set_isa("neon")


def test_environment_variable_forces_the_isa():
    for name in ISAS:
        out = subprocess.run([sys.executable, "-c", "import bbh.core; print(bbh.core.isa())"],
                             env=dict(os.environ, BBH_ISA=name), capture_output=True, text=True, check=True)
        assert out.stdout.strip() == name
