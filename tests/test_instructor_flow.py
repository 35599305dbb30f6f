"""The instructor guide (course/README.md), step by step, with the commands it gives: release to
the exchange, a student fetches and submits, collect; an LMS zip through zip_collect; autograde,
feedback returned through the exchange, grades exported. Runs on m00_foundations (the first module)."""

from __future__ import annotations

import csv
import subprocess
import zipfile

import nbformat
import pytest

from ._nbgrader import NBGRADER, make_course, solved_from_release
from .conftest import REPO, tool_env

pytestmark = [pytest.mark.notebook, pytest.mark.xdist_group("instructor-flow")]
MODULE = "m00_foundations"


def _run(cwd, *args):
    env = tool_env()
    env.pop("ODOLIB_DATA", None)  # as the guide says: the course's environment on PATH, nothing else
    proc = subprocess.run([NBGRADER, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"nbgrader {' '.join(args)}: {proc.stderr[-3000:]}"
    return proc.stdout + proc.stderr


def test_guide_commands_end_to_end(tmp_path):
    course = make_course(tmp_path, [MODULE])
    exchange = str(tmp_path / "exchange")
    root = course.root
    guide = (REPO / "course" / "README.md").read_text()
    for command in ("nbgrader generate_assignment", "nbgrader release_assignment", "nbgrader collect",
                    "nbgrader zip_collect", "nbgrader autograde", "nbgrader generate_feedback",
                    "nbgrader release_feedback", "nbgrader export", "nbgrader fetch_assignment",
                    "nbgrader submit", "nbgrader fetch_feedback"):
        assert command in guide, f"the guide no longer shows `{command}`"

    _run(root, "generate_assignment", MODULE, "--force")
    _run(root, "release_assignment", MODULE)
    # a student on the same machine (the exchange is a shared folder)
    student = tmp_path / "student"
    student.mkdir()
    _run(student, "fetch_assignment", MODULE, "--course", "odometry", f"--Exchange.root={exchange}")
    fetched = student / MODULE / f"{MODULE}.ipynb"
    source = nbformat.read(root / "source" / MODULE / f"{MODULE}.ipynb", as_version=4)
    nbformat.write(solved_from_release(nbformat.read(fetched, as_version=4), source), fetched)
    _run(student, "submit", MODULE, "--course", "odometry", f"--Exchange.root={exchange}")
    _run(root, "collect", MODULE)
    exchange_students = [p.name for p in (root / "submitted").iterdir()]
    assert len(exchange_students) == 1

    # two more students from an LMS download, named "<student>_<notebook>.ipynb"
    archive = root / "downloaded" / MODULE / "archive"
    archive.mkdir(parents=True)
    blank = (root / "release" / MODULE / f"{MODULE}.ipynb").read_text()
    with zipfile.ZipFile(archive / "lms.zip", "w") as z:
        z.writestr(f"bob_{MODULE}.ipynb", blank)
        z.writestr(f"carol_{MODULE}.ipynb", fetched.read_text())
    _run(root, "zip_collect", MODULE)
    assert {"bob", "carol"} <= {p.name for p in (root / "submitted").iterdir()}

    _run(root, "autograde", MODULE)
    _run(root, "generate_feedback", MODULE)
    _run(root, "release_feedback", MODULE, "--student", exchange_students[0])
    _run(student, "fetch_feedback", MODULE, "--course", "odometry", f"--Exchange.root={exchange}")
    assert list((student / MODULE / "feedback").rglob("*.html")), "the student received no feedback"
    _run(root, "export")
    rows = {r["student_id"]: r for r in csv.DictReader(open(root / "grades.csv"))}
    assert set(rows) == {exchange_students[0], "bob", "carol"}
    points = [(c.cell_type, float(c.metadata["nbgrader"]["points"])) for c in source.cells
              if c.metadata.get("nbgrader", {}).get("grade")]
    autograded_max = sum(p for kind, p in points if kind == "code")  # written answers: by hand
    assert float(rows["bob"]["score"]) == 0.0
    assert float(rows["carol"]["score"]) == autograded_max
    assert float(rows[exchange_students[0]]["score"]) == autograded_max
    assert float(rows["carol"]["max_score"]) == sum(p for _, p in points)
