"""JupyterLab as a student meets it, in a real browser (Debian's Chromium driven by Playwright).

`make lab`'s server is started headless on loopback (the make target itself, as in
test_lab_server.py), an exercise notebook is opened in Chromium, the cells up to its first
visible test cell are run through the menus, and the output area must show the stub's
`NotImplementedError` and the check's own message; the nbgrader *Validate* button must be in
the toolbar. A screenshot goes to test-artifacts/. The notebook opened is a copy under
``_build/`` (git-ignored), so the committed release is never touched.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import uuid

import nbformat
import pytest

from . import _browser
from .conftest import REPO, tool_env

pytestmark = [pytest.mark.notebook, pytest.mark.slow, pytest.mark.xdist_group("lab_browser")]

TOKEN = "odolib-browser-test"
EXERCISES = sorted((REPO / "exercises").glob("*/*.ipynb"))


def _first_visible_test(nb) -> int:
    for i, cell in enumerate(nb.cells):
        meta = cell.metadata.get("nbgrader", {})
        if cell.cell_type == "code" and meta.get("grade") and "check(" in cell.source:
            return i
    raise AssertionError("the exercise has no visible test cell")


def _expected_failure(nb, upto: int, folder) -> str:
    """The first line of the check's message, from running the same cells here with Python."""
    code = "\n\n".join(c.source for c in nb.cells[: upto + 1] if c.cell_type == "code")
    probe = textwrap.dedent(f"""
        import traceback
        try:
            exec(compile({code!r}, "exercise", "exec"), {{}})
        except BaseException as exc:
            print(str(exc).strip().splitlines()[0])
        else:
            print("NO FAILURE")
    """)
    out = subprocess.run([sys.executable, "-c", probe], cwd=folder, env=tool_env(), capture_output=True,
                         text=True, timeout=300)
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    assert line and line != "NO FAILURE", f"the untouched exercise passes its first check?\n{out.stderr[-2000:]}"
    return line


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    _browser.require_browser()
    if not EXERCISES:
        pytest.skip("no exercise notebook yet")
    tmp = tmp_path_factory.mktemp("lab-browser")
    port = _browser.free_port()
    env = tool_env(NBGRADER_DB_URL=f"sqlite:///{tmp / 'gradebook.db'}", JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
                   NBGRADER_EXCHANGE=str(tmp / "exchange"), JUPYTERLAB_WORKSPACES_DIR=str(tmp / "workspaces"),
                   JUPYTERLAB_SETTINGS_DIR=str(tmp / "settings"), MPLBACKEND="module://matplotlib_inline.backend_inline")
    # no update check, no news feed (and no question about it): the server stays off the network too
    news = tmp / "settings" / "@jupyterlab" / "apputils-extension" / "notification.jupyterlab-settings"
    news.parent.mkdir(parents=True)
    news.write_text('{"fetchNews": "false", "checkForUpdates": false}')
    args = (f"--no-browser --ip=127.0.0.1 --port={port} --ServerApp.token={TOKEN} --ServerApp.port_retries=0 "
            f"--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate")
    # the student's copy of the first exercise, inside the served tree but git-ignored
    work = REPO / "_build" / "lab-browser" / uuid.uuid4().hex[:8]
    work.mkdir(parents=True)
    source = EXERCISES[0]
    shutil.copy2(source, work / source.name)
    try:
        with _browser.jupyter_server(["make", "-s", "lab", f"LAB_ARGS={args}"], REPO, env, port, TOKEN) as base:
            yield base, work / source.name, source
    finally:
        shutil.rmtree(work, ignore_errors=True)


def test_student_runs_the_first_visible_test_and_sees_the_message(lab):
    base, notebook, source = lab
    nb = nbformat.read(notebook, as_version=4)
    index = _first_visible_test(nb)
    expected = _expected_failure(nb, index, notebook.parent)
    rel = notebook.relative_to(REPO).as_posix()
    with _browser.chromium() as browser:
        page = browser.context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(f"{base}/lab/tree/{rel}?token={TOKEN}", wait_until="domcontentloaded")
        panel = page.locator(".jp-NotebookPanel:not(.lm-mod-hidden)").first
        panel.wait_for(timeout=90_000)
        cells = panel.locator(".jp-Notebook .jp-Cell")
        cells.nth(len(nb.cells) - 1).wait_for(timeout=60_000)
        assert cells.count() == len(nb.cells)
        # the kernel must be up before anything is run
        page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").first.wait_for(timeout=90_000)

        # nbgrader's Validate button in the notebook toolbar
        validate = panel.locator(".jp-Toolbar").get_by_role("button", name="Validate")
        if validate.count() == 0:
            validate = panel.locator(".jp-Toolbar").get_by_text("Validate", exact=True)
        assert validate.count() >= 1, "the nbgrader Validate button is not in the toolbar"

        # select the first visible test cell, run everything above it, then the cell itself
        test_cell = cells.nth(index)
        test_cell.scroll_into_view_if_needed()
        test_cell.locator(".jp-InputPrompt").first.click()
        page.locator(".lm-MenuBar-item", has_text="Run").first.click()
        page.locator(".lm-Menu-item", has_text="Run All Above Selected Cell").first.click()
        # the kernel runs the queued cells in order, so the test cell can be queued right away
        test_cell.locator(".jp-InputPrompt").first.click()
        page.keyboard.press("Shift+Enter")
        output = test_cell.locator(".jp-OutputArea-output")
        output.first.wait_for(timeout=120_000)
        page.wait_for_function("(el) => el.innerText.includes('NotImplementedError')",
                               arg=test_cell.element_handle(), timeout=120_000)
        text = test_cell.locator(".jp-OutputArea").inner_text()
        test_cell.scroll_into_view_if_needed()
        shot = _browser.artifact(f"lab-{source.parent.name}.png")
        page.screenshot(path=str(shot))
    assert "NotImplementedError" in text, f"the output area does not show the stub's error:\n{text[:2000]}"
    assert expected in text, f"the check's message {expected!r} is not in the output area:\n{text[:2000]}"
    assert not errors, f"JupyterLab raised in the page: {errors[:5]}"
    assert not browser.blocked, f"JupyterLab tried to reach the network: {browser.blocked[:5]}"
    assert shot.stat().st_size > 20_000
    # the student's notebook on disk is the unchanged release (nothing saved behind their back)
    assert nbformat.read(notebook, as_version=4).cells == nbformat.read(source, as_version=4).cells
