"""`make lab` serves JupyterLab with the nbgrader extensions and the course: started headless on
loopback (the same make target, with a token and a free port), queried, and stopped."""

from __future__ import annotations

import json
import socket
import subprocess
import urllib.request

import pytest

from ._browser import jupyter_server
from .conftest import BIN, MODULES, REPO, tool_env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str, token: str, timeout: float = 60):
    req = urllib.request.Request(url, headers={"Authorization": f"token {token}"})
    with urllib.request.urlopen(req, timeout=timeout) as resp:
        return json.loads(resp.read().decode())


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    port, token = _free_port(), "odolib-test-token"
    tmp = tmp_path_factory.mktemp("lab")
    env = tool_env(NBGRADER_DB_URL=f"sqlite:///{tmp / 'gradebook.db'}", JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
                   NBGRADER_EXCHANGE=str(tmp / "exchange"))
    args = (f"--no-browser --ip=127.0.0.1 --port={port} --ServerApp.token={token} "
            f"--ServerApp.port_retries=0")
    with jupyter_server(["make", "-s", "lab", f"LAB_ARGS={args}"], REPO, env, port, token, seconds=60) as base:
        yield base, token


def test_contents_lists_the_course(lab):
    base, token = lab
    names = {item["name"] for item in _get(f"{base}/api/contents/", token)["content"]}
    assert {"lectures", "exercises", "solutions", "course"} <= names
    lectures = {i["name"] for i in _get(f"{base}/api/contents/lectures", token)["content"]}
    assert all(f"{m}.ipynb" in lectures for m in MODULES)
    exercises = {i["name"] for i in _get(f"{base}/api/contents/exercises", token)["content"]}
    assert set(MODULES) <= exercises


def test_formgrader_lists_the_assignments(lab):
    base, token = lab
    assignments = _get(f"{base}/formgrader/api/assignments", token)
    names = {a["name"] for a in assignments}
    assert set(MODULES) <= names, f"formgrader sees {sorted(names)}"


def test_nbgrader_lab_extension_enabled():
    out = subprocess.run([str(BIN / "jupyter"), "labextension", "list"], capture_output=True, text=True,
                         env=tool_env())
    text = out.stdout + out.stderr
    line = next((ln for ln in text.splitlines() if "@jupyter/nbgrader" in ln), "")
    assert "enabled" in line and "OK" in line, text
