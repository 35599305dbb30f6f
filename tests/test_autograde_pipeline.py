"""End to end with nbgrader itself, for every module present: one autograde run per module grades
four submissions, and the grades are read back from the gradebook.

* ``solution``: the release with every answer filled in from the source -> full marks;
* ``blank``: the untouched release -> 0;
* ``stub``: the solution with one graded function put back to its stub -> loses exactly the test
  cells that check that function (partial credit works and the cells are independent);
* ``wrong``: the solution with a known-wrong implementation from ``tests/known_wrong/<module>.py``
  -> loses exactly the cells listed there.

The feedback HTML of every submission must contain no hidden test source and no tracebacks.
"""

from __future__ import annotations

import html
import re
import time

import nbformat
import pytest

from ._nbgrader import (grade_id, load_known_wrong, make_course, nbg, notebooks, replace_function,
                        solved_from_release)
from .conftest import MODULES, timing

pytestmark = pytest.mark.notebook

STUDENTS = ("solution", "blank", "stub", "wrong")


def _graded_functions(source: nbformat.NotebookNode) -> list[str]:
    names = []
    for cell in source.cells:
        if nbg(cell).get("solution") and cell.cell_type == "code":
            names += re.findall(r"^def (\w+)\(", cell.source, flags=re.M)
    return names


def _cells_checking(source: nbformat.NotebookNode, function: str) -> set[str]:
    pattern = re.compile(rf"\b{re.escape(function)}\b")
    return {grade_id(c) for c in source.cells
            if nbg(c).get("grade") and c.cell_type == "code" and pattern.search(c.source)}


@pytest.fixture(scope="module", params=[pytest.param(m, marks=pytest.mark.xdist_group(f"grade-{m}"))
                                        for m in MODULES])
def graded(request, tmp_path_factory):
    module = request.param
    tmp = tmp_path_factory.mktemp(f"grade-{module}")
    course = make_course(tmp, [module])
    course.run("generate_assignment", module, "--force")
    from nbgrader.api import Gradebook
    with Gradebook(course.db_url) as gb:
        for student in STUDENTS:
            gb.update_or_create_student(student)

    wrong = load_known_wrong(module)
    sources = {p.name: nbformat.read(p, as_version=4) for p in notebooks(module, course.root / "source")}
    releases = {p.name: nbformat.read(p, as_version=4) for p in notebooks(module, course.root / "release")}
    target_nb = getattr(wrong, "NOTEBOOK", None) or next(iter(sources))
    stub_function = getattr(wrong, "FUNCTION", None) or _graded_functions(sources[target_nb])[0]

    solved = {n: solved_from_release(releases[n], sources[n]) for n in sources}
    submissions = {"solution": solved, "blank": releases}
    stub_source = next(c.source for c in releases[target_nb].cells
                       if nbg(c).get("solution") and f"def {stub_function}(" in c.source)
    submissions["stub"] = {**solved, target_nb: replace_function(solved[target_nb], stub_function, stub_source)}
    if wrong is not None:
        submissions["wrong"] = {**solved, target_nb: replace_function(solved[target_nb], wrong.FUNCTION,
                                                                      wrong.SOURCE)}
    for student, nbs in submissions.items():
        course.submit(student, module, nbs)

    start = time.perf_counter()
    course.run("autograde", module)
    seconds = time.perf_counter() - start
    course.run("generate_feedback", module)
    print(f"\n[autograde] {module}: {len(submissions)} submissions x {len(sources)} notebook(s) "
          f"in {seconds:.1f} s ({seconds / len(submissions):.1f} s per submission)")

    scores: dict[str, dict[str, tuple[float, float]]] = {}
    manual: dict[str, set[str]] = {}
    with Gradebook(course.db_url) as gb:
        for student in submissions:
            scores[student] = {}
            manual[student] = set()
            for name in sources:
                nb = gb.find_submission_notebook(name.removesuffix(".ipynb"), module, student)
                for grade in nb.grades:
                    if grade.cell.cell_type == "code":
                        scores[student][f"{name}:{grade.name}"] = (grade.score, grade.max_score)
                    elif grade.needs_manual_grade:
                        manual[student].add(grade.name)
    return dict(module=module, course=course, sources=sources, scores=scores, manual=manual,
                target_nb=target_nb, stub_function=stub_function, wrong=wrong, seconds=seconds,
                n=len(submissions), submissions=submissions)


def _lost(scores: dict[str, tuple[float, float]]) -> set[str]:
    return {cell for cell, (score, top) in scores.items() if score < top}


def test_solution_earns_full_marks(graded):
    scores = graded["scores"]["solution"]
    assert scores, "no autograded test cells found"
    assert _lost(scores) == set(), f"the solution lost points in {sorted(_lost(scores))}"
    assert graded["manual"]["solution"], "each module needs at least one manually graded answer"


def test_untouched_release_earns_zero(graded):
    scores = graded["scores"]["blank"]
    earned = {cell: s for cell, (s, _) in scores.items() if s > 0}
    assert earned == {}, f"the untouched release earned points in {sorted(earned)}"


def test_one_stubbed_function_loses_exactly_its_cells(graded):
    nb = graded["target_nb"]
    function = graded["stub_function"]
    expected = {f"{nb}:{g}" for g in _cells_checking(graded["sources"][nb], function)}
    assert expected, f"no test cell checks {function}"
    assert _lost(graded["scores"]["stub"]) == expected


def test_known_wrong_submission_loses_exactly_the_declared_points(graded):
    wrong = graded["wrong"]
    if wrong is None:
        pytest.skip(f"no tests/known_wrong/{graded['module']}.py")
    nb = graded["target_nb"]
    expected = {f"{nb}:{g}" for g in wrong.LOSES}
    scores = graded["scores"]["wrong"]
    total = sum(top for _, top in scores.values())
    got = sum(s for s, _ in scores.values())
    assert 0 < got < total
    assert _lost(scores) == expected


def test_autograde_time_per_submission(graded, request):
    per_submission = graded["seconds"] / graded["n"]
    timing(request, f"autograde {graded['module']}: {graded['n']} submissions in {graded['seconds']:.1f} s "
                    f"({per_submission:.1f} s per submission)")
    # a ceiling well above the issues' budgets (60-90 s), so a noisy machine does not flake
    assert per_submission < 150, f"{graded['module']}: {per_submission:.0f} s per submission"


def test_feedback_has_no_hidden_tests_or_tracebacks(graded):
    course = graded["course"]
    module = graded["module"]
    hidden_lines = []
    for nb in graded["sources"].values():
        for cell in nb.cells:
            inside = False
            for line in cell.source.split("\n"):
                if "BEGIN HIDDEN TESTS" in line:
                    inside = True
                elif "END HIDDEN TESTS" in line:
                    inside = False
                elif inside and line.strip():
                    hidden_lines.append(line.strip())
    assert hidden_lines, "the module has no hidden tests"
    for student in graded["submissions"]:
        files = list((course.root / "feedback" / student / module).glob("*.html"))
        assert files, f"no feedback for {student}"
        for f in files:
            text = html.unescape(re.sub(r"<[^>]+>", "", f.read_text()))
            leaked = [line for line in hidden_lines if line in text]
            assert not leaked, f"feedback of {student} shows hidden test source: {leaked[:3]}"
            assert "BEGIN HIDDEN TESTS" not in text
            assert "Traceback (most recent call last)" not in text
            assert not re.search(r"File .*\.py:\d+, in ", text), "feedback shows a traceback frame"
