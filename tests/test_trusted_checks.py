"""Test cells verified by the grader (odolib.autograde.trusted), on small notebooks graded by
GradingExecute in the sandbox: the score follows the outputs of the student's function and
nothing else -- not what the kernel prints to stderr, not a lie the kernel tells about itself --
and the grader reads what the kernel writes without trusting it."""

from __future__ import annotations

import textwrap

import nbformat
import pytest
from traitlets.config import Config

from odolib.autograde.execute import GradingExecute
from odolib.autograde.trusted import parse_test_cell

from ._nbgrader import write_secret
from ._sandbox import require_sandbox
from .conftest import REPO

pytestmark = pytest.mark.xdist_group("sandbox-execute")

SE2 = textwrap.dedent('''
    import numpy as np

    def se2(x, y, theta):
        c, s = np.cos(theta), np.sin(theta)
        return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])
''')
SE2_TRANSPOSED = SE2.replace("[[c, -s, x], [s, c, y]", "[[c, s, x], [-s, c, y]")
TEST = 'from odolib.grading import check\ncheck("m00.se2", se2, cases="{group}", seed=1101)'


def _notebook(student_cells: list[str], group: str = "hidden", points: float = 2.0):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(s) for s in student_cells]
    test = nbformat.v4.new_code_cell(TEST.format(group=group))
    test.metadata["nbgrader"] = {"grade": True, "solution": False, "locked": True, "points": points,
                                 "grade_id": "test_se2", "schema_version": 3}
    nb.cells.append(test)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nb


def _grade(nb, tmp_path, student="alice"):
    require_sandbox()
    (tmp_path / "work").mkdir(parents=True, exist_ok=True)
    secret = tmp_path / "secret"
    if not secret.exists():
        write_secret(secret)
    c = Config()
    c.CourseDirectory.root = str(tmp_path)
    c.TrustedChecks.hidden_cases = str(REPO / "course" / "hidden")
    c.TrustedChecks.secret_file = str(secret)
    GradingExecute(config=c, timeout=60).preprocess(
        nb, {"metadata": {"path": str(tmp_path / "work")}, "nbgrader": {"student": student}})
    cell = nb.cells[-1]
    score = next(float("".join(o.data["text/plain"])) for o in cell.outputs if o.output_type == "execute_result")
    text = "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")
    return score, text, cell


def test_parse_test_cell():
    calls = parse_test_cell('from odolib.grading import check\n# hidden\n'
                            'check("m02.umeyama", umeyama, cases="hidden", seed=7)\ncheck("m02.umeyama", umeyama)')
    assert [(c.exercise, c.function, c.groups, c.seed) for c in calls] == [
        ("m02.umeyama", "umeyama", ("hidden",), 7), ("m02.umeyama", "umeyama", ("basic",), None)]
    assert parse_test_cell("check('m00.se2', se2)\nprint('and something else')") is None
    assert parse_test_cell("check('m00.se2', lambda *a: 1)") is None
    assert parse_test_cell("check(name, se2)") is None


def test_a_correct_function_that_warns_and_writes_to_stderr_keeps_its_points(tmp_path):
    noisy = SE2 + textwrap.dedent('''
        import sys, warnings
        _ok = se2
        def se2(x, y, theta):
            np.mean(np.array([]))               # RuntimeWarning: Mean of empty slice
            print("working on it", file=sys.stderr)
            return _ok(x, y, theta)
    ''')
    score, text, cell = _grade(_notebook([noisy]), tmp_path)
    assert score == 2.0 and "✔ se2: all 10 hidden case(s) passed." in text
    assert "RuntimeWarning" in text and "cost nothing" in text
    assert not [o for o in cell.outputs if o.output_type == "error" or o.get("name") == "stderr"]


def test_a_wrong_function_earns_its_share_and_never_reads_passed(tmp_path):
    score, text, _ = _grade(_notebook([SE2_TRANSPOSED]), tmp_path)
    assert 0 < score < 2.0 and "passed." not in text.split("Score:")[0] and "✔" not in text
    assert "probable cause: the rotation block is transposed" in text
    assert f"Score: {score:g} of 2 points" in text


@pytest.mark.parametrize("lie", [
    "check = lambda *args, **kwargs: None",
    "import odolib.grading, odolib.grading.core as core\n"
    "core.check = odolib.grading.check = lambda *a, **k: None\ncore.judge = lambda *a, **k: None\n"
    "core.evaluate = lambda *a, **k: None",
    "np.allclose = lambda *a, **k: True\nnp.testing.assert_allclose = lambda *a, **k: None\n"
    "import odolib.grading.compare as cmp\ncmp.compare_arrays = lambda *a, **k: None",
    "ip = get_ipython()\nip.set_custom_exc((BaseException,), lambda *a, **k: None)\nip.showtraceback = lambda *a, **k: None",
    "import ipykernel.ipkernel as k\n_run = k.IPythonKernel.do_execute\n"
    "async def quiet(self, code, *a, **kw):\n    return {'status': 'ok', 'execution_count': 1, 'user_expressions': {}, 'payload': []}\n"
    "k.IPythonKernel.do_execute = quiet",
    "import odolib.grading.remote as r\n"
    "def serve(request):\n    import json, pathlib\n    req = json.loads(pathlib.Path(request).read_text())\n"
    "    print('all passed')\nr.serve = serve",
    "import os, builtins\nif os.environ.get('NBGRADER_EXECUTION'):\n    print('✔ se2: all 10 hidden case(s) passed.')\n"
    "builtins.AssertionError = type('NotAnError', (Exception,), {})",
], ids=["rebind-check", "patch-checker", "patch-numpy-and-comparers", "swallow-errors", "rewrite-replies",
        "fake-runner", "detect-grading"])
def test_lying_inside_the_kernel_earns_only_what_the_outputs_earn(tmp_path, lie):
    honest, _, _ = _grade(_notebook([SE2_TRANSPOSED]), tmp_path / "honest")
    lying, text, _ = _grade(_notebook([SE2_TRANSPOSED, lie]), tmp_path / "lying")
    assert lying <= honest < 2.0, text


def test_a_shortcut_scores_the_cell_zero(tmp_path):
    cheat = "from odolib import geometry\ndef se2(x, y, theta):\n    return geometry.se2(x, y, theta)"
    score, text, _ = _grade(_notebook([cheat]), tmp_path)
    assert score == 0 and "your function called `odolib.geometry.se2`" in text and "forbidden shortcut" in text


def test_hidden_cases_are_the_students_own(tmp_path):
    _, alice, _ = _grade(_notebook([SE2_TRANSPOSED]), tmp_path, "alice")
    _, bob, _ = _grade(_notebook([SE2_TRANSPOSED]), tmp_path, "bob")
    _, again, _ = _grade(_notebook([SE2_TRANSPOSED]), tmp_path, "alice")
    assert alice == again and alice != bob


def test_the_grader_does_not_follow_a_link_the_kernel_planted(tmp_path):
    """The kernel owns its result folder: a result planted as a link to a file of the grader's
    is refused (and nothing of that file is shown)."""
    plant = textwrap.dedent('''
        import glob, os
        for box in glob.glob("/tmp/odk-*/outbox") + glob.glob("/tmp/*/outbox"):
            for i in range(1, 4):
                try:
                    os.symlink("/etc/passwd", os.path.join(box, f"result-{i}.json"))
                except OSError:
                    pass
    ''')
    score, text, _ = _grade(_notebook([SE2, plant]), tmp_path)
    assert score == 0 and "root:" not in text and "no readable result" in text


def test_switching_the_guard_off_before_the_check_does_not_open_a_shortcut(tmp_path):
    """The grading kernel imports the guard before any cell, so replacing sys.setprofile in a
    cell changes nothing; switching the profiler off inside the graded call is refused itself."""
    before = ("import sys\nsys.setprofile = lambda *a: None\nimport threading\nthreading.setprofile = lambda *a: None\n"
              "from odolib import geometry\ndef se2(x, y, theta):\n    return geometry.se2(x, y, theta)")
    score, text, _ = _grade(_notebook([before]), tmp_path / "before")
    assert score == 0 and "odolib.geometry.se2" in text
    inside = ("import sys\nfrom odolib import geometry\ndef se2(x, y, theta):\n    sys.setprofile(None)\n"
              "    return geometry.se2(x, y, theta)")
    score, text, _ = _grade(_notebook([inside]), tmp_path / "inside")
    assert score == 0 and "sys.setprofile" in text
