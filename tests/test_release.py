"""The committed release (exercises/) is exactly what nbgrader generates now, and holds neither
solutions nor hidden tests; a student meets stubs that raise NotImplementedError."""

from __future__ import annotations

import filecmp
import re

import nbformat
import pytest

from ._nbgrader import grade_id, make_course, nbg
from .conftest import MODULES, REPO

# one worker generates the release once for the whole module (nbgrader takes ~5 s per assignment)
pytestmark = pytest.mark.xdist_group("release")


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("release")
    course = make_course(tmp, MODULES)
    for module in MODULES:
        course.run("generate_assignment", module, "--force")
    return course.root / "release"


@pytest.mark.parametrize("module", MODULES)
def test_release_matches_generated(module, generated):
    committed = REPO / "exercises" / module
    assert committed.is_dir(), f"exercises/{module} missing: run `make release`"
    fresh = generated / module
    cmp = filecmp.dircmp(fresh, committed, ignore=[".ipynb_checkpoints", "__pycache__"])
    stale = []

    def walk(d, prefix=""):
        stale.extend(f"{prefix}{n} (only in generated)" for n in d.left_only)
        stale.extend(f"{prefix}{n} (only in committed)" for n in d.right_only)
        stale.extend(f"{prefix}{n} (differs)" for n in d.diff_files)
        for name, sub in d.subdirs.items():
            walk(sub, f"{prefix}{name}/")
    walk(cmp)
    # dircmp compares shallowly by stat; compare contents to be sure
    for p in fresh.rglob("*"):
        if p.is_file():
            q = committed / p.relative_to(fresh)
            if q.exists() and p.read_bytes() != q.read_bytes() and f"{p.relative_to(fresh)} (differs)" not in stale:
                stale.append(f"{p.relative_to(fresh)} (differs)")
    assert not stale, f"exercises/{module} is stale: {stale}; run `make release` and commit"


def _solution_lines(source: str) -> list[str]:
    lines, inside = [], False
    for line in source.split("\n"):
        if "### BEGIN SOLUTION" in line:
            inside = True
        elif "### END SOLUTION" in line:
            inside = False
        elif inside and len(line.strip()) > 12:
            lines.append(line.strip())
    return lines


def _hidden_lines(source: str) -> list[str]:
    lines, inside = [], False
    for line in source.split("\n"):
        if "BEGIN HIDDEN TESTS" in line:
            inside = True
        elif "END HIDDEN TESTS" in line:
            inside = False
        elif inside and line.strip():
            lines.append(line.strip())
    return lines


@pytest.mark.parametrize("module", MODULES)
def test_release_has_no_solution_or_hidden_test(module):
    for src_path in sorted((REPO / "solutions" / module).glob("*.ipynb")):
        src = nbformat.read(src_path, as_version=4)
        rel = nbformat.read(REPO / "exercises" / module / src_path.name, as_version=4)
        text = "\n".join(c.source for c in rel.cells)
        for marker in ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "END HIDDEN TESTS",
                       'cases="hidden"'):
            assert marker not in text, f"{src_path.name}: release contains {marker!r}"
        released = {grade_id(c): c for c in rel.cells if nbg(c)}
        for cell in src.cells:
            gid = grade_id(cell)
            if not nbg(cell).get("solution") and not nbg(cell).get("grade"):
                continue
            assert gid in released, f"{src_path.name}: cell {gid} missing from the release"
            out = released[gid].source
            for line in _solution_lines(cell.source) + _hidden_lines(cell.source):
                assert line not in out, f"{src_path.name}: cell {gid} of the release leaks {line!r}"
            if nbg(cell).get("solution") and cell.cell_type == "markdown":
                body = [ln.strip() for ln in cell.source.split("\n") if len(ln.strip()) > 30]
                leaked = [ln for ln in body if ln in text]
                assert not leaked, f"{src_path.name}: model answer of {gid} leaks into the release"


@pytest.mark.parametrize("module", MODULES)
def test_student_sees_stubs_with_docstrings(module):
    for path in sorted((REPO / "exercises" / module).glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        answers = [c for c in nb.cells if nbg(c).get("solution") and c.cell_type == "code"]
        assert answers, f"{path.name}: no answer cells"
        for cell in answers:
            assert "raise NotImplementedError()" in cell.source, f"{grade_id(cell)}: stub must raise NotImplementedError"
            for fn in re.findall(r"^def (\w+)\(", cell.source, flags=re.M):
                body = cell.source.split(f"def {fn}(", 1)[1]
                assert '"""' in body.split("raise NotImplementedError", 1)[0], f"{fn}: the stub needs its docstring"
                assert "->" in body.split(":\n", 1)[0] or "->" in body.split(")", 1)[1].split(":", 1)[0], \
                    f"{fn}: the stub needs a typed signature"
