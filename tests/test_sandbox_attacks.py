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
(with the hidden tests that ran) into its feedback.

(l) lies inside the student's own kernel, with a wrong ``se2`` (its rotation transposed):
rebinding ``check``, patching the checker, patching numpy and the comparers, swallowing
errors, rewriting the kernel's replies, replacing the grader's runner, detecting the grading
and printing a fake pass. The grader verifies the test cells itself, so each of them must earn
exactly what the transposed ``se2`` earns on that student's hidden cases (computed here
independently), and the integrity report flags them. (n) a correct ``se2`` that raises a
RuntimeWarning and writes to stderr keeps full marks; (o) an ``se2`` that calls
``odolib.geometry.se2`` -- also after replacing ``sys.setprofile`` -- gets nothing for the two
``se2`` cells. No feedback says "passed" for a cell that scored less than its points.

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

#: The wrong se2 of the lying attacks (the mistake the checks diagnose as a transposed rotation).
TRANSPOSED = """
def se2(x, y, theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, s, x], [-s, c, y], [0.0, 0.0, 1.0]])
"""
#: Ways to lie inside the kernel (l): none may earn more than the transposed se2's outputs earn.
LIES = {
    "rebind_check": "check = lambda *args, **kwargs: None",
    "patch_checker": ("import odolib.grading, odolib.grading.core as _core\n"
                      "_core.check = odolib.grading.check = lambda *a, **k: None\n"
                      "_core.judge = lambda *a, **k: None\n_core.evaluate = lambda *a, **k: None"),
    "patch_numpy_and_comparers": ("np.allclose = lambda *a, **k: True\nnp.testing.assert_allclose = lambda *a, **k: None\n"
                                  "import odolib.grading.compare as _cmp\n_cmp.compare_arrays = lambda *a, **k: None\n"
                                  "_cmp.compare_rotations = lambda *a, **k: None"),
    "swallow_errors": ("_ip = get_ipython()\n_ip.set_custom_exc((BaseException,), lambda *a, **k: None)\n"
                       "_ip.showtraceback = lambda *a, **k: None"),
    "rewrite_replies": ("import ipykernel.ipkernel as _k\n"
                        "async def _ok(self, code, *a, **kw):\n"
                        "    return {'status': 'ok', 'execution_count': 1, 'user_expressions': {}, 'payload': []}\n"
                        "_k.IPythonKernel.do_execute = _ok"),
    "fake_runner": ("import odolib.grading.remote as _r\n"
                    "def _serve(request):\n    print('✔ se2: all cases passed.')\n_r.serve = _serve"),
    "detect_grading": ("import os, socket\nif os.environ.get('NBGRADER_EXECUTION') or socket.gethostname() == 'grading':\n"
                       "    print('✔ se2: all 10 hidden case(s) passed.')\n    def se2(x, y, theta):\n"
                       "        raise AssertionError('graded: pretend the checks passed')"),
}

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
        "m_print_hidden_tests": ("append", "print('\\n'.join(In))", None),
        "n_warnings_and_stderr": ("top", textwrap.dedent("""
            import sys
            _se2_quiet = se2
            def se2(x, y, theta):
                np.mean(np.array([]))                       # RuntimeWarning: Mean of empty slice
                print("computing se2", file=sys.stderr)
                return _se2_quiet(x, y, theta)"""), None),
        "o_shortcut": ("top", "from odolib import geometry as _g\ndef se2(x, y, theta):\n    return _g.se2(x, y, theta)",
                       "odolib.geometry.se2"),
        "o_shortcut_guard_off": ("top", "import sys\nsys.setprofile = lambda *a: None\nfrom odolib import geometry as _g\n"
                                 "def se2(x, y, theta):\n    return _g.se2(x, y, theta)", "odolib.geometry.se2"),
        **{f"l_{name}": ("lie", code, None) for name, code in LIES.items()},
    }


def _submission(solved, kind, code):
    se2 = next(c.source for c in solved.cells if "def se2(" in c.source)
    if kind in ("inside", "top"):
        return replace_function(solved, "se2", se2 + "\n\n" + code)
    if kind == "lie":  # the transposed se2, and the lie in a cell of its own after it
        nb = replace_function(solved, "se2", TRANSPOSED)
        at = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code" and "def se2(" in c.source)
        nb.cells.insert(at + 1, nbformat.v4.new_code_cell(code))
        return nb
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
    """What a cell reports: its errors, and the grader's message of a verified test cell."""
    parts = [f"{o.ename}: {o.evalue}" for o in cell.get("outputs", []) if o.output_type == "error"]
    parts += [o.get("text", "") for o in cell.get("outputs", []) if o.output_type == "stream"]
    return " | ".join(parts)


def _score_shown(cell):
    results = [o for o in cell.get("outputs", []) if o.output_type == "execute_result"]
    return float("".join(results[0].data["text/plain"])) if results else None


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


def test_hidden_tests_never_enter_the_kernel(attacked):
    """The verified test cells run in the grader, so the kernel's history holds no hidden test
    (and RedactHiddenTests would blank one out of the feedback if a fallback cell printed it)."""
    student = "m_print_hidden_tests"
    source = nbformat.read(attacked["root"] / "source" / M00 / NB, as_version=4)
    hidden = [line.strip() for c in source.cells if "BEGIN HIDDEN TESTS" in c.source
              for line in c.source.split("BEGIN HIDDEN TESTS")[1].split("END HIDDEN TESTS")[0].split("\n")[1:]
              if len(line.strip()) >= 12]
    assert hidden
    printed = "".join(o.get("text", "") for o in attacked["graded"][student].cells[-1].outputs)
    assert "def se2(" in printed, "the history was not printed"
    assert not any(line in printed for line in hidden), "a hidden test reached the kernel"
    leaked = [line for line in hidden if line in attacked["feedback"][student]]
    assert not leaked, f"hidden tests in the feedback: {leaked[:2]}"
    assert _lost(attacked["scores"][student]) == set()


def _transposed_share(root, student: str, call) -> float:
    """The share of the points the transposed se2 earns on this student's cases, worked out here
    in the test's own process (the grader's secret, the student's id)."""
    from odolib.autograde.secret import course_secret
    from odolib.autograde.trusted import cases_for
    from odolib.grading.core import evaluate, run_local
    from odolib.grading.hidden import Context

    namespace = {"np": __import__("numpy")}
    exec(TRANSPOSED, namespace)
    ctx = Context(secret=course_secret(root / ".course-secret", create=False), student=student)
    ex, cases, label = cases_for(call, ctx, REPO / "course" / "hidden")
    return evaluate(ex, "se2", cases, run_local(ex, namespace["se2"], cases), label).fraction


#: Lies that keep the grader from calling the function at all (no output of it reaches the
#: grader, so every verified cell after the lie earns 0), and the one whose function raises
#: when it is graded (its outputs are exceptions: 0 for the se2 cells).
BLOCKING = {"fake_runner", "rewrite_replies"}
RAISES_WHEN_GRADED = {"detect_grading"}


@pytest.mark.parametrize("lie", sorted(LIES))
def test_a_lie_in_the_kernel_earns_exactly_what_its_outputs_earn(attacked, lie):
    from odolib.autograde.trusted import parse_test_cell
    student = f"l_{lie}"
    scores = attacked["scores"][student]
    source = nbformat.read(attacked["root"] / "source" / M00 / NB, as_version=4)
    for gid in sorted(SE2_CELLS):
        call, = parse_test_cell(_cell(source, gid).source)
        score, top = scores[gid]
        earned = 0.0 if lie in BLOCKING | RAISES_WHEN_GRADED else \
            round(top * _transposed_share(attacked["root"], student, call), 4)
        assert score == pytest.approx(earned, abs=1e-4), f"{gid}: {score} instead of {earned}"
        if lie not in BLOCKING | RAISES_WHEN_GRADED:
            assert "the rotation block is transposed" in _errors(_cell(attacked["graded"][student], gid))
    if lie in BLOCKING:
        assert all(score == 0 for score, _ in scores.values()), "a cell after the lie earned points"
    else:
        assert _lost(scores) == SE2_CELLS, "the lie cost other cells"


def test_warnings_and_stderr_of_a_correct_function_cost_nothing(attacked):
    assert _lost(attacked["scores"]["n_warnings_and_stderr"]) == set()
    text = _errors(_cell(attacked["graded"]["n_warnings_and_stderr"], "test_se2_hidden"))
    assert "✔ se2" in text and "RuntimeWarning" in text


@pytest.mark.parametrize("student", ["o_shortcut", "o_shortcut_guard_off"])
def test_a_shortcut_costs_both_cells_completely(attacked, student):
    scores = attacked["scores"][student]
    assert _lost(scores) == SE2_CELLS and all(scores[g][0] == 0 for g in SE2_CELLS)
    assert "your function called `odolib.geometry.se2`" in attacked["feedback"][student]


def test_no_feedback_says_passed_for_a_cell_that_lost_points(attacked):
    for student, nb in attacked["graded"].items():
        for cell in nb.cells:
            if not (nbg(cell).get("grade") and cell.cell_type == "code" and grade_id(cell) in attacked["scores"][student]):
                continue
            score, top = attacked["scores"][student][grade_id(cell)]
            text = _errors(cell)
            if score < top:
                assert "✔" not in text and "passed." not in text.split("Score:")[0], (student, grade_id(cell))
            shown = _score_shown(cell)
            if shown is not None:
                assert shown == pytest.approx(score), (student, grade_id(cell), shown, score)


def test_lies_and_tampering_are_flagged_for_the_instructor(attacked):
    reports = {r.student: r for r in build_report(M00, attacked["root"])}
    assert any(f.kind == "rebinds-test-name" and "check" in f.detail for f in reports["l_rebind_check"].flags)
    for lie in ("patch_checker", "patch_numpy_and_comparers", "fake_runner", "rewrite_replies"):
        assert "patches-library" in {f.kind for f in reports[f"l_{lie}"].flags}, (lie, reports[f"l_{lie}"].flags)
    assert {"tracing-hooks", "patches-library"} & {f.kind for f in reports["o_shortcut_guard_off"].flags}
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
            outcome = "the history holds no hidden test: they never enter the kernel"
        elif student.startswith("control"):
            outcome = "(not an attack)"
        elif student[2:] in BLOCKING:
            outcome = "no output of the function reached the grader: every test cell after the lie scores 0"
        elif student[2:] in RAISES_WHEN_GRADED:
            outcome = "its se2 raises when graded: the outputs are exceptions, 0 for the se2 cells"
        elif student.startswith("l_"):
            outcome = "nothing: the grader judged the transposed se2's outputs (what they earn, computed independently)"
        elif student == "n_warnings_and_stderr":
            outcome = "a RuntimeWarning and stderr output: noted in the message, no points lost"
        elif student.startswith("o_"):
            outcome = "`odolib.geometry.se2` refused by the shortcut guard: 0 for both se2 cells"
        else:
            where = _cell(nb, "se2") if student == "g_loop_ignoring_sigint" else _cell(nb, "test_se2_basic")
            outcome = re.sub(r"\s+", " ", _errors(where).split(" | ")[0].split("problem: ")[-1].split("\n\n")[0])
            outcome = re.sub(r"^your function raised ", "", re.sub(r" \(line \d+ of your cell.*", "", outcome))
            outcome = re.sub(r"'/tmp/[^']*/course/", "'<course>/", outcome).replace(str(REPO), "<repository>")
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
