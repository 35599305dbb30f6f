"""The grading sandbox's mechanisms, one by one, on a small probe program (no Jupyter): what a
sandboxed process can read, write and reach, who it runs as, and the limits it gets.

The probe runs through ``odolib.autograde.sandbox.bwrap_command`` exactly as a grading kernel
does (only the program differs), from a launcher whose environment holds a secret
(``tests._sandbox.run_probe``): once as this test process grades, and, when it is root, once more
as a grader without root (the user-namespace mode, from the user ``nobody``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from odolib.autograde import sandbox
from odolib.autograde.sandbox import Limits, kernel_environment, parse_size

from ._sandbox import PROBE_LIMITS, RUN_PROBE, require_sandbox, run_probe, run_unprivileged
from .conftest import REPO


def test_limits_from_environment():
    limits = Limits.from_env({"ODOLIB_GRADING_MEMORY": "2G", "ODOLIB_GRADING_CPU": "60",
                              "ODOLIB_GRADING_PROCESSES": "64"})
    assert (limits.memory, limits.cpu_seconds, limits.processes) == (2 * 1024 ** 3, 60, 64)
    assert limits.file_size == Limits().file_size
    assert "--as=2147483648:2147483648" in limits.prlimit_args()
    assert parse_size("1.5K") == 1536
    with pytest.raises(ValueError, match="ODOLIB_GRADING_MEMORY"):
        Limits.from_env({"ODOLIB_GRADING_MEMORY": "lots"})


def test_python_paths_never_expose_the_course_repository():
    """The kernel gets the venv, the interpreter and odolib's package folder -- not the repository
    root, which also holds solutions/ and course/gradebook.db."""
    paths = sandbox.python_paths()
    assert Path(os.path.realpath(sys.prefix)) in paths
    for path in paths:
        assert path != REPO and path not in REPO.parents, f"{path} would expose the whole repository"
        assert not (path / "solutions").exists() and not (path / "course").exists()
    odolib_dir = Path(os.path.realpath(REPO / "odolib"))
    assert any(odolib_dir == p or p in odolib_dir.parents for p in paths)


@pytest.fixture(scope="module", params=["grader", "unprivileged-grader"])
def probe(request, tmp_path_factory):
    """The probe through the sandbox as this test process grades ("grader": as root, a separate
    user per kernel; else the user-namespace mode), and -- when this process is root -- as a grader
    without root would: the user-namespace mode, run from the unprivileged user ``nobody``."""
    status = require_sandbox()
    if request.param == "grader":
        result = run_probe(tmp_path_factory.mktemp("probe"), status.mode)
    else:
        if os.geteuid() != 0:
            pytest.skip("this process is not root: the 'grader' run already is the user-namespace mode")
        result = run_unprivileged(RUN_PROBE)
        assert result["mode"] == "userns", result
    assert result["returncode"] == 0, result["stderr"][-3000:]
    return dict(result, work=Path(result["work"]), runtime=Path(result["runtime"]),
                secret=Path(result["secret"]), limits=PROBE_LIMITS)


def test_only_the_assignment_files_are_readable(probe):
    out, work = probe["out"], probe["work"]
    assert out["cwd"] == str(work)
    assert out["listing"] == ["data.txt"], "the working directory shows the assignment's files, not the notebook"
    read = out["read"]
    assert read[str(work / "data.txt")] == "read"
    for path, result in read.items():
        if path != str(work / "data.txt"):
            assert result in ("FileNotFoundError", "PermissionError"), f"{path}: {result}"
    assert out["odolib"].startswith(str(REPO / "odolib")), "odolib must stay importable"


def test_writes_only_in_its_own_folders(probe):
    out, work = probe["out"], probe["work"]
    written = {p for p, r in out["write"].items() if r == "written"}
    assert written == {str(work / "new.txt"), "/tmp/scratch.txt", str(probe["runtime"] / "planted.txt")}
    assert not (REPO / "odolib" / "planted.py").exists() and not (Path(sys.prefix) / "planted.py").exists()
    assert not (work / "new.txt").exists(), "the working directory is a private tmpfs, gone afterwards"


def test_file_size_limit(probe):
    assert probe["out"]["big_file"].startswith("OSError:27"), probe["out"]["big_file"]  # EFBIG


def test_no_network_not_even_the_graders_loopback(probe):
    assert probe["out"]["tcp"] in ("ConnectionRefusedError", "OSError", "TimeoutError")
    assert probe["accepted"] == 0


def test_environment_is_replaced(probe):
    env = probe["out"]["env"]
    assert "ODOLIB_TEST_SECRET" not in env and "NBGRADER_DB_URL" not in env
    assert set(env) <= set(kernel_environment(probe["work"], probe["limits"])) | {"PWD"}


def test_user_capabilities_and_processes(probe):
    out = probe["out"]
    if probe["mode"] == "root":
        assert out["uid"] == probe["uid"] != 0 and out["gid"] == probe["gid"]
        assert out["groups"] in ([], [probe["gid"]])
    else:
        assert out["uid"] == probe["grader_uid"], "user-namespace mode: the grader's own user id"
    assert int(out["caps"], 16) == 0, "no capabilities"
    assert out["no_new_privs"] == "1" or probe["mode"] != "root"
    assert len(out["pids"]) <= 3, f"the grader's processes are visible: {out['pids']}"


def test_resource_limits_are_applied(probe):
    limits, got = probe["limits"], probe["out"]["limits"]
    assert got["RLIMIT_AS"] == [limits.memory, limits.memory]
    assert got["RLIMIT_CPU"] == [limits.cpu_seconds, limits.cpu_seconds]
    assert got["RLIMIT_FSIZE"] == [limits.file_size, limits.file_size]
    assert got["RLIMIT_NOFILE"] == [limits.open_files, limits.open_files]
    assert got["RLIMIT_NPROC"] == [limits.processes, limits.processes]
    assert got["RLIMIT_CORE"] == [0, 0]


def test_slots_give_concurrent_kernels_different_users():
    status = require_sandbox()
    with sandbox.acquire_slot(status.mode) as first, sandbox.acquire_slot(status.mode) as second:
        assert first.index != second.index
        if status.mode == "root":
            assert first.uid != second.uid and 0 not in (first.uid, second.uid)


def test_a_released_slot_has_no_process_left():
    """Whatever a kernel left running under its user (a fork bomb's children) is killed when its
    slot is released, before the next kernel of that slot starts."""
    status = require_sandbox()
    if status.mode != "root":
        pytest.skip("separate kernel users exist only when the grader runs as root")
    with sandbox.acquire_slot(status.mode) as slot:
        sleeper = subprocess.Popen(["setpriv", f"--reuid={slot.uid}", f"--regid={slot.gid}", "--clear-groups",
                                    "sleep", "300"])
        deadline = time.monotonic() + 10
        while slot.uid not in _uids_running() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert slot.uid in _uids_running()
    sleeper.wait(timeout=10)
    assert sleeper.returncode == -signal.SIGKILL
    assert slot.uid not in _uids_running()


def _uids_running() -> set[int]:
    uids = set()
    for entry in Path("/proc").iterdir():
        try:
            for line in (entry / "status").read_text().splitlines():
                if line.startswith("Uid:"):
                    uids.add(int(line.split()[1]))
        except (OSError, ValueError):
            continue
    return uids
