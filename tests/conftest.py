"""Fixtures shared by the tests (helpers live in helpers.py)."""
from __future__ import annotations

import pytest

from helpers import MESHES


@pytest.fixture(params=MESHES)
def mesh_name(request):
    return request.param


@pytest.fixture
def llvm_variant():
    """Mitsuba's llvm_ad_rgb variant, set again after the test (which may switch variants)."""
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    yield
    mi.set_variant("llvm_ad_rgb")
