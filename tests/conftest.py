"""Shared fixtures of the test suite: where things are, and how to run nbgrader and notebooks.

Every course-level test discovers the modules present (``solutions/*/``, ``lectures/*.ipynb``), so a
new module is covered without new test code.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MODULES = sorted(p.name for p in (REPO / "solutions").iterdir() if p.is_dir() and not p.name.startswith("."))
LECTURES = sorted((REPO / "lectures").glob("*.ipynb"))


def tool_env(**extra: str) -> dict[str, str]:
    """Environment for subprocesses: the venv's bin first on PATH (nbgrader calls `alembic`)."""
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("ODOLIB_DATA", str(REPO / ".odolib-data"))
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    env.update(extra)
    return env


# Kernels started by the tests inherit these (nbclient starts them from this process).
os.environ.update({k: v for k, v in tool_env().items() if k in ("PATH", "ODOLIB_DATA", "MPLBACKEND",
                                                                   "PYDEVD_DISABLE_FILE_VALIDATION")})


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


def timing(request, text: str) -> None:
    """Record a measured time for the end-of-run summary (works with xdist workers, whose
    prints are captured): ``timing(request, "lecture m00: 4.2 s (budget 60 s)")``."""
    request.node.user_properties.append(("timing", text))
    print(f"\n[{text}]")


def pytest_terminal_summary(terminalreporter):
    lines = []
    for reports in terminalreporter.stats.values():
        for rep in reports:
            for key, value in getattr(rep, "user_properties", ()):
                if key == "timing" and value not in lines:
                    lines.append(value)
    if not lines:
        return
    lines.sort()
    terminalreporter.section("measured times (also in test-artifacts/timings.txt)")
    for line in lines:
        terminalreporter.write_line(line)
    out = REPO / "test-artifacts"
    out.mkdir(exist_ok=True)
    (out / "timings.txt").write_text("\n".join(lines) + "\n")


def pytest_collection_modifyitems(config, items):
    # Notebook tests are the slow ones: run them first so the two workers stay busy to the end.
    items.sort(key=lambda item: 0 if item.get_closest_marker("notebook") else 1)
