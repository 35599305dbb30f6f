"""Running nbgrader for real in a temporary course directory, as an instructor would.

The temporary course loads the course's own ``course/nbgrader_config.py`` (timeouts, feedback
preprocessors, stubs) and only moves the directories: source = a copy of ``solutions/``, its own
gradebook, release, submitted, autograded and feedback folders.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import nbformat

from .conftest import BIN, REPO, tool_env

NBGRADER = str(BIN / "nbgrader")


def grade_id(cell) -> str | None:
    return cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")


def nbg(cell) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {})


def notebooks(module: str, root: Path = REPO / "solutions") -> list[Path]:
    return sorted((root / module).glob("*.ipynb"))


@dataclass
class Course:
    root: Path

    def run(self, *args: str, check: bool = True, timeout: int = 900) -> subprocess.CompletedProcess:
        """``nbgrader ARGS`` in the course folder as the instructor guide says to run it: with the
        course's environment on PATH and nothing else set -- in particular no ``ODOLIB_DATA``: the
        course's configuration finds the data cache itself."""
        env = tool_env()
        env.pop("ODOLIB_DATA", None)
        proc = subprocess.run([NBGRADER, *args], cwd=self.root, env=env, text=True,
                              capture_output=True, timeout=timeout)
        if check and proc.returncode != 0:
            raise AssertionError(f"nbgrader {' '.join(args)} failed ({proc.returncode}):\n"
                                 f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
        return proc

    @property
    def db_url(self) -> str:
        return f"sqlite:///{self.root / 'gradebook.db'}"

    def submit(self, student: str, module: str, notebooks: dict[str, nbformat.NotebookNode]) -> None:
        folder = self.root / "submitted" / student / module
        folder.mkdir(parents=True, exist_ok=True)
        for name, nb in notebooks.items():
            nbformat.write(nb, folder / name)
        (folder / "timestamp.txt").write_text("2026-01-01 12:00:00.000000 UTC")


def sandbox_config() -> str:
    """Config lines for a temporary course: grading runs in the sandbox (as the course config
    says) where it is available; where it is not (no bubblewrap, no root or user namespaces),
    the pipeline tests grade without it and warn -- except in CI, which must have it."""
    from odolib.autograde.sandbox import status

    st = status()
    if st.available or os.environ.get("CI", "").lower() == "true":
        return ""
    warnings.warn(f"grading WITHOUT the sandbox in this test run: {st.reason}", stacklevel=2)
    return "c.GradingExecute.allow_unsandboxed = True\n"


def make_course(tmp: Path, modules: list[str]) -> Course:
    root = tmp / "course"
    (root / "source").mkdir(parents=True)
    for m in modules:
        shutil.copytree(REPO / "solutions" / m, root / "source" / m)
    config = REPO / "course" / "nbgrader_config.py"
    (root / "nbgrader_config.py").write_text(
        "c = get_config()\n"
        f"load_subconfig({str(config)!r})\n"
        f"c.CourseDirectory.root = {str(root)!r}\n"
        "c.CourseDirectory.source_directory = 'source'\n"
        "c.CourseDirectory.release_directory = 'release'\n"
        f"c.CourseDirectory.db_url = 'sqlite:///{root / 'gradebook.db'}'\n"
        f"c.Exchange.root = {str(tmp / 'exchange')!r}\n"
        f"c.TrustedChecks.cache_dir = {str(GRADER_CACHE)!r}\n"
        "c.TrustedChecks.variants = 2\n"
        + sandbox_config())
    write_secret(root / ".course-secret")
    return Course(root)


#: The tests' course secret (fixed, so that the hidden sequences cached in GRADER_CACHE are reused
#: from one test run to the next) and the grader-private cache of those sequences.
TEST_SECRET = "odolib-test-secret-not-for-real-courses-0123456789abcdef"
GRADER_CACHE = REPO / ".grader-cache-tests"


def write_secret(path: Path, secret: str = TEST_SECRET) -> None:
    path.write_text(secret + "\n")
    path.chmod(0o600)


# ------------------------------------------------------------------------------ submissions

def solved_from_release(release: nbformat.NotebookNode, source: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The release notebook with every answer cell filled in from the source (what a student who
    solved everything would submit)."""
    answers = {grade_id(c): c.source for c in source.cells if nbg(c).get("solution")}
    nb = nbformat.from_dict(json.loads(json.dumps(release)))
    for cell in nb.cells:
        gid = grade_id(cell)
        if nbg(cell).get("solution") and gid in answers:
            cell.source = strip_markers(answers[gid])
    return nb


def strip_markers(source: str) -> str:
    keep = [line for line in source.split("\n")
            if "### BEGIN SOLUTION" not in line and "### END SOLUTION" not in line]
    return "\n".join(keep)


def replace_function(nb: nbformat.NotebookNode, function: str, source: str) -> nbformat.NotebookNode:
    """A copy of ``nb`` whose answer cell defining ``function`` holds ``source`` instead."""
    nb = nbformat.from_dict(json.loads(json.dumps(nb)))
    hits = [c for c in nb.cells if nbg(c).get("solution") and c.cell_type == "code"
            and f"def {function}(" in c.source]
    if len(hits) != 1:
        raise AssertionError(f"expected one answer cell defining {function}(), found {len(hits)}")
    hits[0].source = source
    return nb


def load_known_wrong(module: str):
    """tests/known_wrong/<module>.py: FUNCTION, SOURCE, LOSES (grade ids of the cells it must lose),
    NOTEBOOK (optional, for modules with several notebooks)."""
    path = Path(__file__).parent / "known_wrong" / f"{module}.py"
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location(f"known_wrong_{module}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def python() -> str:
    return sys.executable
