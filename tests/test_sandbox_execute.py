"""GradingExecute, the autograde Execute of the course, on small notebooks: a dead or hung
kernel costs the cell that was running and nothing else, output is capped but errors are
never lost, and without a sandbox it refuses unless told otherwise."""

from __future__ import annotations

import os

import nbformat
import pytest

from odolib.autograde import execute as grading_execute
from odolib.autograde.execute import GradingExecute
from odolib.autograde.kernel import SandboxUnavailable
from odolib.autograde.sandbox import SandboxStatus

from ._sandbox import require_sandbox, run_unprivileged

pytestmark = pytest.mark.xdist_group("sandbox-execute")


def _notebook(*sources: str):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(s) for s in sources]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nb


def _run(nb, tmp_path, **traits):
    GradingExecute(**{"timeout": 20, **traits}).preprocess(nb, {"metadata": {"path": str(tmp_path)}})
    return nb


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _errors(cell) -> list[tuple[str, str]]:
    return [(o.ename, o.evalue) for o in cell.outputs if o.output_type == "error"]


def test_a_dead_kernel_costs_one_cell_and_the_state_is_restored(tmp_path):
    require_sandbox()
    nb = _run(_notebook("x = 41", "x += 1", "import os\nos._exit(7)", "print('x =', x)"), tmp_path)
    assert _errors(nb.cells[2])[0][0] == "KernelDied"
    assert "exited with status 7" in _errors(nb.cells[2])[0][1]
    assert _text(nb.cells[3]) == "x = 42\n", "the cells before were run again, once each"
    assert not _errors(nb.cells[3])


def test_a_kernel_that_ignores_the_interrupt_costs_one_cell(tmp_path):
    require_sandbox()
    nb = _run(_notebook("x = 1", "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nwhile True: pass",
                        "print('x =', x)"), tmp_path, timeout=5)
    (ename, evalue), = _errors(nb.cells[1])
    assert ename == "CellTimeoutError" and "ignored the interrupt" in evalue
    assert _text(nb.cells[2]) == "x = 1\n"


def test_an_interruptible_loop_is_interrupted_and_the_kernel_kept(tmp_path):
    require_sandbox()
    nb = _run(_notebook("import os\npid = os.getpid()\nx = 1", "while True: pass", "print(x, os.getpid() == pid)"),
              tmp_path, timeout=5)
    assert "CellTimeoutError" in {ename for ename, _ in _errors(nb.cells[1])}
    assert _text(nb.cells[2]) == "1 True\n", "same kernel: no restart for a loop that obeys the interrupt"


def test_restarts_are_bounded(tmp_path):
    require_sandbox()
    nb = _run(_notebook("import os", "os._exit(1)", "os._exit(2)", "print('late')"), tmp_path, max_restarts=1)
    assert _errors(nb.cells[1])[0][0] == "KernelDied"
    assert _errors(nb.cells[2])[0][0] == "KernelDied"
    assert _errors(nb.cells[3])[0][0] == "NotRun" and _text(nb.cells[3]) == ""


def test_output_is_capped_but_errors_are_kept(tmp_path):
    require_sandbox()
    nb = _run(_notebook("print('x' * 3_000_000)", "for i in range(100):\n    print('y' * 50_000)",
                        "print('z' * 2_000_000)\nraise ValueError('boom ' * 100_000)"),
              tmp_path, max_output_bytes=100_000)
    for cell in nb.cells:
        assert len(_text(cell)) < 100_000 + 200
        assert "[grader]" in _text(cell) and "dropped" in _text(cell)
    (ename, evalue), = _errors(nb.cells[2])
    assert ename == "ValueError" and evalue.startswith("boom") and len(evalue) < 30_000


def test_refuses_without_a_sandbox_unless_allowed(tmp_path, monkeypatch):
    monkeypatch.setattr(grading_execute, "status", lambda: SandboxStatus(False, None, "no bubblewrap here"))
    monkeypatch.delenv("ODOLIB_UNSANDBOXED", raising=False)
    with pytest.raises(SandboxUnavailable, match="no bubblewrap here.*ODOLIB_UNSANDBOXED=1"):
        _run(_notebook("print(1)"), tmp_path)
    nb = _run(_notebook("print(1)"), tmp_path, allow_unsandboxed=True)
    assert _text(nb.cells[0]) == "1\n"


# A grader without root: GradingExecute from the user nobody, so that the kernel runs in
# bubblewrap's user-namespace mode (same file-system view, network and limits; the grader's uid).
RUN_AS_GRADER_WITHOUT_ROOT = """
import json, os, tempfile
from pathlib import Path
import nbformat
from odolib.autograde.execute import GradingExecute
from odolib.autograde.sandbox import status
home = Path(os.environ["HOME"])
(home / "secret.txt").write_text("the grader's secret")
work = Path(tempfile.mkdtemp())
nb = nbformat.v4.new_notebook()
nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nb.cells = [nbformat.v4.new_code_cell(c) for c in (
    "import os\\nprint(os.getuid())",
    f"print(open({str(home / 'secret.txt')!r}).read())",
    "import numpy as np\\nprint(int(np.arange(7).sum() * 2))",
    "while True: pass")]
GradingExecute(timeout=10).preprocess(nb, {"metadata": {"path": str(work)}})
print(json.dumps({"mode": status().mode, "uid": os.getuid(),
                  "cells": [{"text": "".join(o.get("text", "") for o in c.outputs if o.output_type == "stream"),
                             "errors": [o.ename for o in c.outputs if o.output_type == "error"]}
                            for c in nb.cells]}))
"""


def test_grading_without_root_in_a_user_namespace():
    require_sandbox()
    if os.geteuid() != 0:
        pytest.skip("this process is not root: the tests above already grade in the user-namespace mode")
    got = run_unprivileged(RUN_AS_GRADER_WITHOUT_ROOT)
    assert got["mode"] == "userns"
    uid, secret, numpy, loop = got["cells"]
    assert uid["text"] == f"{got['uid']}\n" and not uid["errors"], "the grader's own user id, no error"
    assert secret["errors"] == ["FileNotFoundError"], "the grader's files are not in the sandbox"
    assert numpy["text"] == "42\n", "the course's environment is importable"
    assert "CellTimeoutError" in loop["errors"], "the time limit holds"
