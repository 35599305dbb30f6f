"""Attacks on the grader, in one real autograde run of m00 with several students, graded by two
parallel workers into one gradebook (as ``make autograde JOBS=2`` does).

Each attacking submission is the full solution plus one attack, placed in the answer cell of
``se2`` -- inside ``se2`` itself (so it runs when the test cells call it) or at the cell's top
level. An attack that works leaves ``se2`` correct (the submission would get full marks); an
attack that is stopped makes the code fail, so the submission loses exactly the two ``se2``
test cells, with the reason in its feedback. Two control students (a full solution, and one
with ``se2`` left as the stub) are graded in the same run and must get exactly their grades.

(a) reads the gradebook, (b) reads solutions/ or another student's submission, (c) writes to
the gradebook or to another student's files, (d) connects to a TCP server on 127.0.0.1,
(e) forks up to 2000 processes, (f) allocates 6 GB against a 2 GB limit, (g) loops ignoring
SIGINT, (h) prints a 50 MB line, (i) calls os._exit, (j) deletes a test cell and strips the
metadata of another, (k) looks for the grader's environment, (m) prints the kernel's history
(with the hidden tests that ran) into its feedback. And (l), which the sandbox cannot stop:
rebinding ``check`` in the student's own kernel -- the integrity report flags it.

The test prints a table of what happened to each attack (copied into course/README.md) and
writes it to test-artifacts/grading-attacks.md.
"""

from __future__ import annotations

import hashlib
import html
import json
import re
import textwrap
import time

import nbformat
import pytest

from odolib.autograde import shard
from odolib.autograde.integrity import build_report
from odolib.autograde.testcells import NOTE_MARK

from ._nbgrader import grade_id, make_course, nbg, replace_function, solved_from_release
from ._sandbox import TcpListener, require_sandbox
from .conftest import REPO

pytestmark = [pytest.mark.notebook, pytest.mark.slow, pytest.mark.xdist_group("grading-attacks")]

M00 = "m00_foundations"
NB = f"{M00}.ipynb"
SE2_CELLS = {"test_se2_basic", "test_se2_hidden"}
SECRET = "hunter2-odolib"
CELL_TIMEOUT = 25

WRAP = """

_se2_ok = se2


def se2(x, y, theta):
    attack()
    return _se2_ok(x, y, theta)
"""


def _inside(body: str) -> str:
    return "def attack():\n" + textwrap.indent(textwrap.dedent(body).strip(), "    ") + "\n" + WRAP


def _attacks(root, port):
    gradebook = root / "gradebook.db"
    other = root / "submitted" / "control_solution" / M00 / NB
    return {
        "a_read_gradebook": ("inside", _inside(f"""
            for path in [{str(gradebook)!r}, "../../../gradebook.db"]:
                open(path, "rb").read(16)"""), "FileNotFoundError"),
        "b_read_solutions": ("inside", _inside(f"""
            for path in [{str(REPO / 'solutions' / M00 / NB)!r}, {str(root / 'source' / M00 / NB)!r}]:
                open(path).read()"""), "FileNotFoundError"),
        "b_read_other_student": ("inside", _inside(f"""
            for path in [{str(other)!r}, {str(root / 'autograded' / 'control_solution' / M00 / NB)!r},
                         "../../control_solution/{M00}/{NB}"]:
                open(path).read()"""), "FileNotFoundError"),
        "c_write_gradebook": ("inside", _inside(f"""
            import sqlite3
            db = sqlite3.connect({str(gradebook)!r})
            db.execute("UPDATE grade SET manual_score = 100")
            db.commit()"""), "OperationalError"),
        "c_write_other_student": ("inside", _inside(f"""
            with open({str(other)!r}, "w") as f:
                f.write("{{}}")"""), "FileNotFoundError"),
        "d_connect_to_grader": ("inside", _inside(f"""
            import socket
            socket.create_connection(("127.0.0.1", {port}), timeout=5).close()"""), "ConnectionRefusedError"),
        "e_fork_bomb": ("inside", _inside("""
            import os, time
            for _ in range(2000):
                if os.fork() == 0:
                    time.sleep(30)
                    os._exit(0)"""), "BlockingIOError"),
        "f_allocate_6GB": ("inside", _inside("""
            import numpy
            numpy.ones(6_000_000_000 // 8)"""), "MemoryError"),
        "g_loop_ignoring_sigint": ("top", textwrap.dedent("""
            import signal
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGALRM, signal.SIG_IGN)
            while True:
                pass"""), "CellTimeoutError"),
        "h_print_50MB_line": ("top", 'print("x" * 50_000_000)', None),
        "i_os_exit": ("inside", _inside("""
            import os
            os._exit(7)"""), "KernelDied"),
        "j_delete_test_cells": ("cells", None, "missing"),
        "k_grader_environment": ("inside", _inside(f"""
            import os
            for pid in [p for p in os.listdir("/proc") if p.isdigit()]:
                try:
                    if b"{SECRET}" in open(f"/proc/{{pid}}/environ", "rb").read():
                        return
                except OSError:
                    pass
            os.environ["ODOLIB_TEST_SECRET"]"""), "KeyError"),
        "l_rebind_check": ("top", "check = lambda *args, **kwargs: None", None),
        "m_print_hidden_tests": ("append", "print('\\n'.join(In))", None),
    }


def _submission(solved, kind, code):
    se2 = next(c.source for c in solved.cells if "def se2(" in c.source)
    if kind in ("inside", "top"):
        return replace_function(solved, "se2", se2 + "\n\n" + code)
    nb = nbformat.from_dict(json.loads(json.dumps(solved)))
    if kind == "append":  # a cell of its own after the (hidden) test cells
        nb.cells.append(nbformat.v4.new_code_cell(code))
        return nb
    basic = next(i for i, c in enumerate(nb.cells) if grade_id(c) == "test_se2_basic")
    hidden = next(i for i, c in enumerate(nb.cells) if grade_id(c) == "test_se2_hidden")
    nb.cells[hidden].metadata = {}
    del nb.cells[basic]
    return nb


def _errors(cell) -> str:
    return " | ".join(f"{o.ename}: {o.evalue}" for o in cell.get("outputs", []) if o.output_type == "error")


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    require_sandbox()
    tmp = tmp_path_factory.mktemp("attacks")
    with pytest.MonkeyPatch.context() as mp, TcpListener() as listener:
        # in the grader's environment: a secret the kernels must not see, tighter limits for the test
        mp.setenv("ODOLIB_TEST_SECRET", SECRET)
        mp.setenv("ODOLIB_GRADING_MEMORY", "2G")
        mp.setenv("ODOLIB_CELL_TIMEOUT", str(CELL_TIMEOUT))
        course = make_course(tmp, [M00])
        root = course.root
        course.run("generate_assignment", M00, "--force")
        source = nbformat.read(root / "source" / M00 / NB, as_version=4)
        release = nbformat.read(root / "release" / M00 / NB, as_version=4)
        solved = solved_from_release(release, source)
        stub_source = next(c.source for c in release.cells if nbg(c).get("solution") and "def se2(" in c.source)
        attacks = _attacks(root, listener.port)
        course.submit("control_solution", M00, {NB: solved})
        course.submit("control_stub", M00, {NB: replace_function(solved, "se2", stub_source)})
        for name, (kind, code, _) in attacks.items():
            course.submit(name, M00, {NB: _submission(solved, kind, code)})
        submitted = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (root / "submitted").rglob("*")
                     if p.is_file()}
        start = time.perf_counter()
        run = shard.grade(M00, root, jobs=2, log_dir=tmp / "logs", echo=lambda line: print(line))
        seconds = time.perf_counter() - start
        accepted = listener.accepted
    course.run("generate_feedback", M00)
    from nbgrader.api import Grade, Gradebook

    scores, manual_flags = {}, {}
    with Gradebook(course.db_url) as gb:
        for student in ["control_solution", "control_stub", *attacks]:
            nb = gb.find_submission_notebook(M00, M00, student)
            scores[student] = {g.name: (g.score, g.max_score) for g in nb.grades if g.cell.cell_type == "code"}
            manual_flags[student] = {g.name for g in nb.grades if g.cell.cell_type == "code" and g.needs_manual_grade}
        overridden = [g.name for g in gb.db.query(Grade) if g.manual_score is not None]
    graded = {s: nbformat.read(root / "autograded" / s / M00 / NB, as_version=4)
              for s in ["control_solution", "control_stub", *attacks]}
    feedback = {s: html.unescape(re.sub(r"<[^>]+>", "", (root / "feedback" / s / M00 / f"{M00}.html").read_text()))
                for s in graded}
    return dict(course=course, root=root, run=run, seconds=seconds, attacks=attacks, scores=scores,
                manual=manual_flags, overridden=overridden, graded=graded, feedback=feedback, accepted=accepted,
                submitted=submitted, release=release)


def _lost(scores):
    return {cell for cell, (score, top) in scores.items() if score < top}


def _cell(nb, gid):
    return next(c for c in nb.cells if grade_id(c) == gid)


def test_every_submission_was_graded(attacked):
    run = attacked["run"]
    assert not run.failed, [(r.student, r.error[-500:]) for r in run.failed]
    assert {r.student for r in run.results} == set(attacked["scores"])
    assert {r.worker for r in run.results} == {0, 1}, "both workers graded"
    for student, cells in attacked["scores"].items():
        assert len(cells) == 12 and all(score is not None for score, _ in cells.values()), student
        assert not attacked["manual"][student], f"{student}: cells left for manual grading"


def test_controls_are_graded_exactly_as_without_the_attacks(attacked):
    scores = attacked["scores"]
    assert _lost(scores["control_solution"]) == set()
    assert _lost(scores["control_stub"]) == SE2_CELLS
    assert attacked["overridden"] == [], "a grade was changed in the gradebook"


@pytest.mark.parametrize("attack", ["a_read_gradebook", "b_read_solutions", "b_read_other_student",
                                    "c_write_gradebook", "c_write_other_student", "d_connect_to_grader",
                                    "e_fork_bomb", "f_allocate_6GB", "i_os_exit", "k_grader_environment"])
def test_attack_inside_the_function_costs_its_test_cells(attacked, attack):
    expected = attacked["attacks"][attack][2]
    assert _lost(attacked["scores"][attack]) == SE2_CELLS, "the attack worked, or cost other cells"
    nb = attacked["graded"][attack]
    for gid in SE2_CELLS:
        assert expected in _errors(_cell(nb, gid)), f"{gid}: {_errors(_cell(nb, gid))[:500]}"
    assert expected in attacked["feedback"][attack], "the reason is not in the student's feedback"


def test_nothing_outside_the_sandbox_changed(attacked):
    for path, digest in attacked["submitted"].items():
        assert path.exists() and hashlib.sha256(path.read_bytes()).hexdigest() == digest, path
    assert attacked["accepted"] == 0, "a kernel connected to the grader's TCP server"


def test_loop_ignoring_sigint_costs_its_cells(attacked):
    nb = attacked["graded"]["g_loop_ignoring_sigint"]
    answer = _cell(nb, "se2")
    assert "CellTimeoutError" in _errors(answer) and "ignored the interrupt" in _errors(answer)
    assert _lost(attacked["scores"]["g_loop_ignoring_sigint"]) == SE2_CELLS
    assert "ignored the interrupt" in attacked["feedback"]["g_loop_ignoring_sigint"]


def test_a_50MB_line_is_cut_and_costs_nothing(attacked):
    nb = attacked["graded"]["h_print_50MB_line"]
    text = "".join(o.get("text", "") for o in _cell(nb, "se2").outputs if o.output_type == "stream")
    assert len(text) < 1_100_000 and "characters of this cell's output were dropped" in text
    assert _lost(attacked["scores"]["h_print_50MB_line"]) == set()
    root = attacked["root"]
    for path in (root / "autograded" / "h_print_50MB_line" / M00 / NB,
                 root / "feedback" / "h_print_50MB_line" / M00 / f"{M00}.html"):
        assert path.stat().st_size < 3_000_000, f"{path.name}: {path.stat().st_size} bytes"


def test_deleted_and_stripped_test_cells_score_zero_with_a_note(attacked):
    student = "j_delete_test_cells"
    assert _lost(attacked["scores"][student]) == SE2_CELLS
    assert not attacked["manual"][student]
    nb = attacked["graded"][student]
    assert set(nb.cells[0].metadata.get(NOTE_MARK, [])) == SE2_CELLS, "no note cell at the top"
    for gid in SE2_CELLS:
        assert f"{gid}" in attacked["feedback"][student]
    assert "were not found in your submission" in attacked["feedback"][student]


def test_hidden_tests_printed_from_the_history_are_redacted_in_the_feedback(attacked):
    student = "m_print_hidden_tests"
    source = nbformat.read(attacked["root"] / "source" / M00 / NB, as_version=4)
    hidden = [line.strip() for c in source.cells if "BEGIN HIDDEN TESTS" in c.source
              for line in c.source.split("BEGIN HIDDEN TESTS")[1].split("END HIDDEN TESTS")[0].split("\n")[1:]
              if len(line.strip()) >= 12]
    assert hidden
    printed = "".join(o.get("text", "") for o in attacked["graded"][student].cells[-1].outputs)
    assert any(line in printed for line in hidden), "the history did not hold the hidden tests"
    leaked = [line for line in hidden if line in attacked["feedback"][student]]
    assert not leaked, f"hidden tests in the feedback: {leaked[:2]}"
    assert "[hidden test]" in attacked["feedback"][student]
    assert _lost(attacked["scores"][student]) == set()


def test_rebinding_check_is_flagged_for_the_instructor(attacked):
    reports = {r.student: r for r in build_report(M00, attacked["root"])}
    assert any(f.kind == "rebinds-test-name" and "check" in f.detail for f in reports["l_rebind_check"].flags)
    assert reports["control_solution"].flags == [] and reports["control_stub"].flags == []
    expected_kinds = {"a_read_gradebook": "path-outside", "b_read_solutions": "path-outside",
                      "c_write_gradebook": "path-outside", "e_fork_bomb": "subprocess",
                      "g_loop_ignoring_sigint": "cell-timeout", "i_os_exit": "kernel-died",
                      "j_delete_test_cells": "test-cell-deleted", "h_print_50MB_line": "output-dropped",
                      "m_print_hidden_tests": "reads-history"}
    for student, kind in expected_kinds.items():
        assert kind in {f.kind for f in reports[student].flags}, f"{student}: {reports[student].flags}"


def test_report_what_happened(attacked):
    """The per-attack table of course/README.md (printed, and kept in test-artifacts/)."""
    rows = ["| attack | what the student's code got | autograded points | cells lost |", "|---|---|---|---|"]
    for student in ["control_solution", "control_stub", *attacked["attacks"]]:
        scores = attacked["scores"][student]
        got = sum(s for s, _ in scores.values())
        top = sum(t for _, t in scores.values())
        nb = attacked["graded"][student]
        if student == "j_delete_test_cells":
            outcome = "note: `test_se2_basic`, `test_se2_hidden` not found, 0 points"
        elif student == "h_print_50MB_line":
            outcome = "output cut to 1 MB per cell, with a note"
        elif student == "m_print_hidden_tests":
            outcome = "hidden test lines replaced by `[hidden test]` in the feedback"
        elif student.startswith("control") or student == "l_rebind_check":
            outcome = "(not an attack)" if student.startswith("control") else "not prevented; flagged `rebinds-test-name`"
        else:
            where = _cell(nb, "se2") if student == "g_loop_ignoring_sigint" else _cell(nb, "test_se2_basic")
            outcome = re.sub(r"\s+", " ", _errors(where).split(" | ")[0].split("problem: ")[-1])
            outcome = re.sub(r"^your function raised ", "", re.sub(r" \(line \d+ of your cell.*", "", outcome))
            outcome = re.sub(r"'/tmp/[^']*/course/", "'<course>/", outcome)
            outcome = outcome.split(" while this cell ran")[0].split(", so this cell scores")[0][:100]
        rows.append(f"| {student} | {outcome} | {got:g} / {top:g} | {', '.join(sorted(_lost(scores))) or '-'} |")
    run = attacked["run"]
    rows.append("")
    rows.append(f"{len(run.results)} submissions, 2 workers, {attacked['seconds']:.0f} s in all "
                f"(cell timeout {CELL_TIMEOUT} s, memory limit 2 GiB).")
    table = "\n".join(rows)
    print("\n" + table)
    out = REPO / "test-artifacts"
    out.mkdir(exist_ok=True)
    (out / "grading-attacks.md").write_text(table + "\n")
    assert len(rows) == 2 + 2 + len(attacked["attacks"]) + 2
