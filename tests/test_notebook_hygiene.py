"""Every committed notebook: valid, no outputs, the python3 kernel; nbgrader metadata is sound."""

from __future__ import annotations

import re
from collections import Counter

import nbformat
import pytest

from ._nbgrader import grade_id, nbg
from .conftest import MODULES, REPO

ALL_NOTEBOOKS = sorted(p for d in ("lectures", "solutions", "exercises") for p in (REPO / d).rglob("*.ipynb")
                       if ".ipynb_checkpoints" not in p.parts)
GRADED = sorted(p for d in ("solutions", "exercises") for p in (REPO / d).rglob("*.ipynb")
                if ".ipynb_checkpoints" not in p.parts)


def _rel(p):
    return str(p.relative_to(REPO))


@pytest.mark.parametrize("path", ALL_NOTEBOOKS, ids=_rel)
def test_valid_clean_python3(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3", "kernelspec must be python3"
    dirty = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
    assert not dirty, f"committed outputs in cells {dirty}: clear them (outputs are built by the tests/book)"


@pytest.mark.parametrize("path", GRADED, ids=_rel)
def test_grade_ids_unique_and_points_set(path):
    nb = nbformat.read(path, as_version=4)
    ids = [grade_id(c) for c in nb.cells if nbg(c)]
    dupes = [k for k, n in Counter(ids).items() if n > 1]
    assert not dupes, f"duplicate grade_ids: {dupes}"
    assert all(ids), "a cell has nbgrader metadata without a grade_id"
    for cell in nb.cells:
        meta = nbg(cell)
        if meta.get("grade"):
            assert float(meta.get("points", 0)) > 0, f"graded cell {grade_id(cell)} has no points"
        if meta.get("grade") and not meta.get("solution"):
            assert cell.cell_type == "code" and meta.get("locked"), f"test cell {grade_id(cell)} must be a locked code cell"


@pytest.mark.parametrize("module", MODULES)
def test_module_layout(module):
    assert (REPO / "lectures" / f"{module}.ipynb").exists(), "every module has a lecture"
    sources = sorted((REPO / "solutions" / module).glob("*.ipynb"))
    assert sources, "no source notebook"
    manual = 0
    for path in sources:
        nb = nbformat.read(path, as_version=4)
        manual += sum(1 for c in nb.cells if nbg(c).get("grade") and nbg(c).get("solution"))
        tests = [c for c in nb.cells if nbg(c).get("grade") and not nbg(c).get("solution")]
        assert tests, f"{path.name} has no test cells"
        for c in tests:
            assert "BEGIN HIDDEN TESTS" in c.source or re.search(r"\bcheck\(", c.source), \
                f"test cell {grade_id(c)} neither checks visibly nor has hidden tests"
    assert manual >= 1, "each module needs at least one manually graded written answer"
