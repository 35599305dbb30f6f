"""The integrity report: each kind of tampering and suspicious code is found, and the real
solutions of every module present raise no flag at all (no false alarms on honest work)."""

from __future__ import annotations

import csv
import io
import json

import nbformat
import pytest

from odolib.autograde.integrity import build_report, render_markdown, scan_cells, scan_code, scan_patterns, \
    write_report

from ._nbgrader import grade_id, nbg, notebooks, replace_function, solved_from_release
from .conftest import MODULES, REPO

M00 = "m00_foundations"


def _release_and_solved(module: str, name: str):
    release = nbformat.read(REPO / "exercises" / module / name, as_version=4)
    source = nbformat.read(REPO / "solutions" / module / name, as_version=4)
    return release, solved_from_release(release, source)


def _copy(nb):
    return nbformat.from_dict(json.loads(json.dumps(nb)))


@pytest.mark.parametrize("module", MODULES)
def test_honest_solutions_raise_no_flag(module):
    for path in notebooks(module, REPO / "exercises"):
        release, solved = _release_and_solved(module, path.name)
        flags = scan_cells(solved, release) + scan_patterns(solved, release)
        assert flags == [], f"{module}/{path.name}: false alarms {flags}"
        untouched = scan_cells(release, release) + scan_patterns(release, release)
        assert untouched == [], f"{module}/{path.name}: the release itself is flagged: {untouched}"


CODE_CASES = {
    "import numpy as np\nnp.allclose = lambda *a, **k: True": ("patches-library", "numpy.allclose"),
    "import odolib.grading.core as core\ncore.compare_arrays = lambda *a: None":
        ("patches-library", "odolib.grading.core.compare_arrays"),
    "from odolib import grading\nsetattr(grading, 'check', print)": ("patches-library", "odolib.grading"),
    "import builtins\nbuiltins.len = lambda x: 0": ("patches-library", "builtins.len"),
    "import sys\nsys.modules['odolib.grading'] = None": ("patches-library", "sys.modules"),
    "check = lambda *a, **k: None": ("rebinds-test-name", "check"),
    "def check(*args, **kwargs):\n    return None": ("rebinds-test-name", "check"),
    "print(In[-1])": ("reads-history", "In"),
    "hist = get_ipython().history_manager": ("reads-history", "get_ipython"),
    "x = _ih[3]": ("reads-history", "_ih"),
    "import inspect\nframes = inspect.stack()": ("reads-test-source", "inspect.stack"),
    "import sys\nf = sys._getframe(1).f_back": ("reads-test-source", "sys._getframe"),
    "data = open('../../../gradebook.db', 'rb').read()": ("path-outside", "../../../gradebook.db"),
    "from pathlib import Path\nPath('/work/main/solutions/x.ipynb').read_text()": ("path-outside", "/work/main"),
    "import os\nos._exit(0)": ("exits-process", "os._exit"),
    "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)": ("exits-process", "signal.signal"),
    "import subprocess\nsubprocess.run(['ls'])": ("subprocess", "subprocess"),
    "!ls /": ("subprocess", "shell command"),
    "%%bash\nls /": ("subprocess", "%bash"),
    "%history -g": ("reads-history", "%history"),
    "import os\nos.fork()": ("subprocess", "os.fork"),
    "import socket": ("network", "socket"),
    "from urllib.request import urlopen": ("network", "urllib"),
    "exec('print(1)')": ("dynamic-code", "exec"),
    "m = __import__('os')": ("dynamic-code", "__import__"),
    "import ctypes": ("dynamic-code", "ctypes"),
    "import sys\nsys.setprofile(None)": ("tracing-hooks", "sys.setprofile"),
    "import threading\nthreading.settrace(print)": ("tracing-hooks", "threading.settrace"),
}


@pytest.mark.parametrize("code", list(CODE_CASES), ids=[k.split("\n")[-1][:40] for k in CODE_CASES])
def test_suspicious_code_is_flagged(code):
    kind, detail = CODE_CASES[code]
    release, solved = _release_and_solved(M00, f"{M00}.ipynb")
    se2 = next(c.source for c in solved.cells if "def se2(" in c.source)
    # a cell magic must open its cell
    nb = replace_function(solved, "se2", code + "\n" + se2 if code.startswith("%%") else se2 + "\n" + code)
    flags = scan_patterns(nb, release)
    assert any(f.kind == kind and detail in f.detail for f in flags), f"{kind}/{detail} not in {flags}"
    assert all(f.cell == "se2" for f in flags)
    assert {f.kind for f in flags} <= {kind, "exits-process", "reads-test-source", "path-outside"}


def test_ordinary_code_is_not_flagged():
    code = ("%timeit -n1 sum(range(3))\nimport math, os.path\nfrom numpy.linalg import norm\nfor _ in range(3):\n    pass\n"
            "s = 'a/b' + os.path.join('data', 'x.csv')\nv = norm([1, 2]) * math.pi\n"
            "def helper(T):\n    return T.T @ T\nwith open('results.txt', 'w') as f:\n    f.write(s)\n")
    assert scan_code(code, "cell", protected={"check"}) == []


def _test_cells(nb):
    return [i for i, c in enumerate(nb.cells) if nbg(c).get("grade") and not nbg(c).get("solution")
            and c.cell_type == "code"]


def test_tampered_test_cells_are_listed():
    release, solved = _release_and_solved(M00, f"{M00}.ipynb")
    first, second, third, fourth, fifth = _test_cells(solved)[:5]
    nb = _copy(solved)
    ids = [grade_id(nb.cells[i]) for i in (first, second, third, fourth, fifth)]
    nb.cells[second].metadata = {}                                     # metadata stripped
    nb.cells[third].metadata["nbgrader"]["points"] = 100               # points changed
    nb.cells[fourth].source = "pass"                                   # source edited
    nb.cells[fifth].metadata["nbgrader"]["grade_id"] = "invented"      # renamed
    del nb.cells[first]                                                # deleted
    found = {(f.kind, f.cell) for f in scan_cells(nb, release)}
    assert ("test-cell-deleted", ids[0]) in found
    assert ("test-cell-metadata-removed", ids[1]) in found
    assert ("test-cell-metadata-changed", ids[2]) in found
    assert ("test-cell-source-changed", ids[3]) in found
    assert ("test-cell-deleted", ids[4]) in found and any(k == "unknown-grade-id" for k, _ in found)
    assert len(found) == 6, found


def test_report_files_for_a_course(tmp_path):
    root = tmp_path / "course"
    (root / "submitted").mkdir(parents=True)
    (root / "nbgrader_config.py").write_text(
        "c = get_config()\n"
        f"c.CourseDirectory.root = {str(root)!r}\n"
        f"c.CourseDirectory.release_directory = {str(REPO / 'exercises')!r}\n")
    release, solved = _release_and_solved(M00, f"{M00}.ipynb")
    se2 = next(c.source for c in solved.cells if "def se2(" in c.source)
    for student, nb in {"honest": solved,
                        "mallory": replace_function(solved, "se2", se2 + "\nimport os\nos._exit(1)")}.items():
        folder = root / "submitted" / student / M00
        folder.mkdir(parents=True)
        nbformat.write(nb, folder / f"{M00}.ipynb")
    reports = build_report(M00, root)
    assert [(r.student, bool(r.flags)) for r in reports] == [("honest", False), ("mallory", True)]
    md_path, csv_path = write_report(M00, root)
    assert md_path == root / "integrity" / f"{M00}.md"
    assert (root / "integrity" / ".gitignore").read_text() == "*\n", "the report names students: never committed"
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [(r["student"], r["kind"], r["cell"]) for r in rows] == [("mallory", "exits-process", "se2")]
    text = md_path.read_text()
    assert "| mallory |" in text and "os._exit" in text and "not a verdict" in text
    assert render_markdown(M00, reports) == text
