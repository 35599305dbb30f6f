"""Sharded grading into one gradebook, with real nbgrader runs of m00 (in the sandbox):

* SQLite, one machine: 12 submissions graded by 1 worker, then again (from scratch) by 2
  workers; both runs give exactly the expected grade of every cell of every student, with no
  lost and no duplicated rows. The test prints the wall times and the speed-up (the figures of
  course/README.md; also written to test-artifacts/sharded-grading.md).
* PostgreSQL, "several machines": a real server from Debian's packages on 127.0.0.1; two
  graders run at the same time, each on its share of the class (``shard=(1, 2)`` with 2 workers,
  ``shard=(2, 2)`` with 1 worker), into the same database; every grade is checked.
"""

from __future__ import annotations

import shutil
import threading

import nbformat
import pytest

from odolib.autograde import shard

from ._nbgrader import make_course, nbg, replace_function, solved_from_release
from ._sandbox import PostgresServer, require_sandbox
from .conftest import REPO

pytestmark = [pytest.mark.notebook, pytest.mark.slow]

M00 = "m00_foundations"
NB = f"{M00}.ipynb"
SE2_CELLS = {"test_se2_basic", "test_se2_hidden"}


def _course(tmp, db_url: str | None = None):
    course = make_course(tmp, [M00])
    if db_url:
        with open(course.root / "nbgrader_config.py", "a") as f:
            f.write(f"c.CourseDirectory.db_url = {db_url!r}\n")
    course.run("generate_assignment", M00, "--force")
    source = nbformat.read(course.root / "source" / M00 / NB, as_version=4)
    release = nbformat.read(course.root / "release" / M00 / NB, as_version=4)
    solved = solved_from_release(release, source)
    stub = next(c.source for c in release.cells if nbg(c).get("solution") and "def se2(" in c.source)
    kinds = {"solution": solved, "blank": release, "stub": replace_function(solved, "se2", stub)}
    test_cells = {nbg(c)["grade_id"] for c in source.cells if nbg(c).get("grade") and c.cell_type == "code"}
    expected_lost = {"solution": set(), "blank": test_cells, "stub": SE2_CELLS}
    return course, kinds, expected_lost, len([c for c in source.cells if nbg(c).get("grade")])


def _submit(course, kinds, plan: dict[str, str]) -> None:
    for student, kind in plan.items():
        course.submit(student, M00, {NB: kinds[kind]})


def _grades(db_url: str, students):
    """{student: {cell: (score, max)}} for the code cells, and the row counts of the gradebook."""
    from nbgrader.api import Grade, Gradebook, SubmittedAssignment

    with Gradebook(db_url) as gb:
        out = {}
        for student in students:
            nb = gb.find_submission_notebook(M00, M00, student)
            out[student] = {g.name: (g.score, g.max_score) for g in nb.grades if g.cell.cell_type == "code"}
        counts = {"grades": gb.db.query(Grade).count(), "submissions": gb.db.query(SubmittedAssignment).count()}
    return out, counts


def _check(grades, plan, expected_lost, cells_per_notebook, counts):
    for student, kind in plan.items():
        lost = {cell for cell, (score, top) in grades[student].items() if score is None or score < top}
        assert lost == expected_lost[kind], f"{student} ({kind}): lost {sorted(lost)}"
        assert len(grades[student]) == 12
    assert counts == {"grades": len(plan) * cells_per_notebook, "submissions": len(plan)}, counts


def _reset(course, students) -> None:
    """Forget every submission's grading, so that the next run must write every grade anew."""
    from nbgrader.api import Gradebook

    with Gradebook(course.db_url) as gb:
        for student in students:
            gb.remove_submission(M00, student)
    shutil.rmtree(course.root / "autograded")


@pytest.mark.xdist_group("sharded-sqlite")
def test_sqlite_one_worker_then_two_workers(tmp_path):
    require_sandbox()
    course, kinds, expected_lost, cells = _course(tmp_path)
    plan = {f"s{i:02d}": "solution" for i in range(1, 9)}
    plan.update({"b01": "blank", "b02": "blank", "t01": "stub", "t02": "stub"})
    _submit(course, kinds, plan)

    one = shard.grade(M00, course.root, jobs=1)
    grades_one, counts_one = _grades(course.db_url, plan)
    _check(grades_one, plan, expected_lost, cells, counts_one)
    _reset(course, plan)
    two = shard.grade(M00, course.root, jobs=2)
    grades_two, counts_two = _grades(course.db_url, plan)
    _check(grades_two, plan, expected_lost, cells, counts_two)
    assert grades_one == grades_two
    assert not one.failed and not two.failed
    assert {r.worker for r in two.results} == {0, 1}

    busy = sum(r.seconds for r in two.results)
    lines = ["| workers | wall time | per submission | speed-up |", "|---|---|---|---|",
             f"| 1 | {one.seconds:.1f} s | {one.seconds / len(plan):.2f} s | 1.00 |",
             f"| 2 | {two.seconds:.1f} s | {two.seconds / len(plan):.2f} s | {one.seconds / two.seconds:.2f} |",
             "", f"{len(plan)} submissions of {M00} (8 solved, 2 blank, 2 with a stub), sandboxed, SQLite "
                 f"gradebook; wall times include starting the workers. With 2 workers the submissions took "
                 f"{busy:.1f} s of grading in all ({busy / two.seconds:.2f} graded at a time on average)."]
    table = "\n".join(lines)
    print("\n" + table)
    out = REPO / "test-artifacts"
    out.mkdir(exist_ok=True)
    (out / "sharded-grading.md").write_text(table + "\n")


@pytest.mark.xdist_group("sharded-postgres")
def test_postgresql_gradebook_graded_from_two_machines(tmp_path):
    require_sandbox()
    with PostgresServer() as server:
        course, kinds, expected_lost, cells = _course(tmp_path, server.url)
        plan = {"student01": "solution", "student02": "blank", "student03": "stub", "student04": "solution",
                "student05": "solution", "student06": "stub", "student07": "solution", "student08": "blank"}
        _submit(course, kinds, plan)
        shares = {k: [s for s in plan if shard.in_shard(s, (k, 2))] for k in (1, 2)}
        assert shares[1] and shares[2] and sorted(shares[1] + shares[2]) == sorted(plan)
        runs = {}

        def machine(k: int, jobs: int) -> None:
            runs[k] = shard.grade(M00, course.root, jobs=jobs, shard=(k, 2), echo=lambda line: print(f"[machine {k}] {line}"))

        threads = [threading.Thread(target=machine, args=(1, 2)), threading.Thread(target=machine, args=(2, 1))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=900)
        assert set(runs) == {1, 2}, "a grader did not finish"
        for k in (1, 2):
            assert sorted(r.student for r in runs[k].results) == sorted(shares[k])
            assert not runs[k].failed, [(r.student, r.error[-300:]) for r in runs[k].failed]
        grades, counts = _grades(server.url, plan)
        _check(grades, plan, expected_lost, cells, counts)
        assert not (course.root / "gradebook.db").exists(), "grades went to SQLite instead of PostgreSQL"
