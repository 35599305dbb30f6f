"""Every solution notebook passes all its tests, as nbgrader's Validator sees it (it executes the
notebook; `nbgrader validate` on the command line always exits 0, so the Python API is used)."""

from __future__ import annotations

import time

import pytest

from .conftest import MODULES, REPO, timing

pytestmark = pytest.mark.notebook

SOLUTIONS = [p for m in MODULES for p in sorted((REPO / "solutions" / m).glob("*.ipynb"))]


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.parent.name + "/" + p.name)
def test_solution_passes_validator(path, request):
    from nbgrader.validator import Validator
    start = time.perf_counter()
    result = Validator().validate(str(path))
    seconds = time.perf_counter() - start
    timing(request, f"validate {path.parent.name}/{path.name}: {seconds:.1f} s")
    problems = {k: v for k, v in result.items() if v}
    assert not problems, f"the solution does not pass its own tests: {problems}"
