"""Fixtures shared by the tests (helpers live in helpers.py)."""
from __future__ import annotations

import pytest

from helpers import MESHES


@pytest.fixture(params=MESHES)
def mesh_name(request):
    return request.param
