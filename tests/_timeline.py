"""A pytest plugin that writes when each test ran on which worker (``-p tests._timeline``):
test-artifacts/timeline-<worker>.tsv with start, end [s since the epoch] and the test id."""

from __future__ import annotations

import os
import time
from pathlib import Path

_start: dict[str, float] = {}


def pytest_runtest_logstart(nodeid, location):
    _start[nodeid] = time.time()


def pytest_runtest_logfinish(nodeid, location):
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    out = Path(__file__).resolve().parents[1] / "test-artifacts" / f"timeline-{worker}.tsv"
    out.parent.mkdir(exist_ok=True)
    with out.open("a") as f:
        f.write(f"{_start.pop(nodeid, time.time()):.1f}\t{time.time():.1f}\t{nodeid}\n")
