"""No script of a submission runs in anyone's browser: the real formgrader and the feedback HTML,
in Chromium, on one submission that carries every way we know of putting script into a
notebook -- while its plot and its equation still show.

The submission (m00, solved) has the vectors in a written answer, in markdown cells of its
own, in cell attachments and metadata, in the notebook's widget state, and in a code cell whose
outputs (made while it is autograded in the sandbox) are HTML, JavaScript, markdown, SVG and a
widget. Every vector, if it ran, would call ``CANARY('<name>')``, which sets ``document.title``
and appends to ``window.top.__pwned``. First the same notebook, autograded, is rendered by
plain nbconvert (``sanitize_html`` off): the canaries fire there, so the vectors are live.
Then the course's pipeline: ``nbgrader autograde`` and ``generate_feedback`` with the course's
configuration, the formgrader of a Jupyter server started on loopback with a token, and the
feedback file: no canary fires, no link goes to ``javascript:`` or ``data:``, the matplotlib
plot is an image that loaded, MathJax typeset the equation, and the feedback page's
Content-Security-Policy refuses a script added to it. Screenshots go to test-artifacts/.
"""

from __future__ import annotations

import base64
import json
import os
import re
import time
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell

from ._browser import artifact, chromium, free_port, jupyter_server, require_browser, static_server
from ._nbgrader import make_course, nbg, solved_from_release
from ._sandbox import need
from .conftest import BIN, tool_env

pytestmark = [pytest.mark.notebook, pytest.mark.xdist_group("sanitized-html")]

M00 = "m00_foundations"
NB = f"{M00}.ipynb"
MATHJAX = Path("/usr/share/javascript/mathjax")
CDN = "https://cdnjs.cloudflare.com/ajax/libs/mathjax/2.7.7/"


def canary(name: str) -> str:
    return (f"document.title='PWNED:{name}';(window.top.__pwned=window.top.__pwned||[]).push('{name}')")


def _b64(text: str) -> str:
    return base64.b64encode(text.encode()).decode()


MARKDOWN_VECTORS = {
    "md-img-onerror": f'<img src="x" onerror="{canary("md-img-onerror")}">',
    "md-svg-onload": f'<svg onload="{canary("md-svg-onload")}"><circle r="4"/></svg>',
    "md-script": f"<script>{canary('md-script')}</script>",
    "md-details-ontoggle": f'<details open ontoggle="{canary("md-details-ontoggle")}"><summary>s</summary>x</details>',
    "md-iframe-srcdoc": f'<iframe srcdoc="<script>{canary("md-iframe-srcdoc")}</script>"></iframe>',
    "md-js-link": f'<a class="vector" href="javascript:{canary("md-js-link")}">a javascript: link</a> and '
                  f'[a markdown link](javascript:{canary("md-md-link")})',
    "md-data-url": f'<a class="vector" href="data:text/html;base64,{_b64("<script>alert(1)</script>")}">data link</a>'
                   f'<img src="data:image/svg+xml,<svg xmlns=\'http://www.w3.org/2000/svg\' onload=\'{canary("md-data-svg")}\'/>">',
    "md-object-embed": f'<object data="data:text/html;base64,{_b64("<script>parent.x=1</script>")}"></object>'
                       f'<embed src="data:image/svg+xml;base64,{_b64("<svg onload=alert(1)/>")}">',
    "md-form": '<form action="/api/terminals" method="post"><button id="vector-button">send</button></form>',
    "md-style-import": "<style>@import url(https://evil.example/x.css); body{display:none}</style>",
    "md-attachment": "![an attached svg](attachment:evil.svg) ![an attached html](attachment:evil.html)",
    "md-math-href": "$\\href{javascript:" + canary("md-math-href") + "}{\\text{click}}$",
}

def _output_cell() -> str:
    """A code cell whose outputs, made when it runs, carry script of every output type."""
    def img(name):
        return '<img src="x" onerror="' + canary(name) + '">'
    svg = ('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10" onload="' + canary("out-svg") + '">'
           '<script>' + canary("out-svg-script") + '</script><circle cx="5" cy="5" r="4"/></svg>')
    iframe = '<iframe src="javascript:' + canary("out-raw-iframe") + '"></iframe>'
    return "\n".join([
        "from IPython.display import HTML, SVG, Javascript, Markdown, display",
        "import ipywidgets",
        "display(HTML(" + repr(img("out-html")) + "))",
        "display(Javascript(" + repr(canary("out-javascript")) + "))",
        "display(Markdown(" + repr(img("out-markdown") + " *markdown output*") + "))",
        "display(SVG(" + repr(svg) + "))",
        "display({'text/html': " + repr(iframe) + "}, raw=True)",
        "display(ipywidgets.HTML(" + repr(img("out-widget")) + "))",
    ])


OUTPUT_CELL = _output_cell()

PLOT_CELL = """
import matplotlib.pyplot as plt
from IPython.display import display
fig, ax = plt.subplots(figsize=(4, 3))
ax.plot([0, 1, 2, 3], [0, 1, 0, 1], "o-")
ax.set_title("a plot of the submission")
display(fig)
plt.close(fig)
"""

EQUATION = "The submission's equation: $$e^{i\\pi} + 1 = 0$$"


def _attacker(release, source) -> nbformat.NotebookNode:
    nb = solved_from_release(release, source)
    answer = next(c for c in nb.cells if nbg(c).get("solution") and c.cell_type == "markdown")
    answer.source = "My answer, with a picture: " + MARKDOWN_VECTORS["md-img-onerror"]
    nb.cells.append(new_markdown_cell(EQUATION))
    for name, html in MARKDOWN_VECTORS.items():
        cell = new_markdown_cell(f"**{name}**: {html}")
        if name == "md-attachment":
            cell.attachments = {
                "evil.svg": {"image/svg+xml": _b64(f'<svg xmlns="http://www.w3.org/2000/svg" onload="{canary("att-svg")}"/>')},
                "evil.html": {"text/html": _b64(f"<script>{canary('att-html')}</script>")}}
        nb.cells.append(cell)
    nb.cells.append(new_code_cell(PLOT_CELL))
    code = new_code_cell(OUTPUT_CELL)
    code.metadata = {"tags": ['x" onmouseover="' + canary("cell-tag") + '"'], "jupyter": {"source_hidden": False}}
    code["id"] = 'bad" onclick="' + canary("cell-id")
    nb.cells.append(code)
    nb.metadata["widgets"] = {"application/vnd.jupyter.widget-state+json": {"version_major": 2, "version_minor": 0,
                              "state": {"m1": {"model_name": "HTMLModel", "model_module": "@jupyter-widgets/controls",
                                               "model_module_version": "2.0.0",
                                               "state": {"value": f'<img src=x onerror="{canary("nb-widget-state")}">'}}}}}
    return nb


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    require_browser()
    need(MATHJAX.joinpath("MathJax.js").is_file(), "Debian's MathJax 2 (the stand-in for the CDN) is missing",
         "apt-get install libjs-mathjax (environment/apt-packages.txt)")
    tmp = tmp_path_factory.mktemp("sanitized")
    course = make_course(tmp, [M00])
    course.run("generate_assignment", M00, "--force")
    source = nbformat.read(course.root / "source" / M00 / NB, as_version=4)
    release = nbformat.read(course.root / "release" / M00 / NB, as_version=4)
    course.submit("attacker", M00, {NB: _attacker(release, source)})
    folder = course.root / "submitted" / "attacker" / M00  # files the formgrader would serve as they are
    (folder / "evil.html").write_text(f"<script>{canary('file-html')}</script>")
    (folder / "evil.svg").write_text(f'<svg xmlns="http://www.w3.org/2000/svg" onload="{canary("file-svg")}"/>')
    course.run("autograde", M00)
    course.run("generate_feedback", M00)
    (tmp / "nbgrader_config.py").write_text(
        f"c = get_config()\nload_subconfig({str(course.root / 'nbgrader_config.py')!r})\n")
    mirror = tmp / "mathjax-mirror"
    mirror.mkdir()
    for entry in MATHJAX.iterdir():
        (mirror / entry.name).symlink_to(entry)
    (mirror / "latest.js").symlink_to(MATHJAX / "unpacked" / "latest.js")
    return dict(tmp=tmp, course=course, mirror=mirror, source=source)


def _unsafe_render(course) -> Path:
    """The submission executed by plain nbclient and rendered by plain nbconvert (no sanitising)."""
    from nbclient import NotebookClient
    from nbconvert import HTMLExporter
    nb = nbformat.read(course.root / "submitted" / "attacker" / M00 / NB, as_version=4)
    for index, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{index}"  # plain nbconvert refuses a notebook with an invalid cell id
    NotebookClient(nb, timeout=120, allow_errors=True, kernel_name="python3",
                   resources={"metadata": {"path": str(course.root)}}).execute()
    html, _ = HTMLExporter(template_name="lab").from_notebook_node(nb)
    out = course.root / "unsafe-render.html"
    out.write_text(html)
    return out


def _wait_typeset(page, timeout: float = 30.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if page.evaluate("document.querySelectorAll('.MathJax_CHTML, .MathJax, mjx-container').length") > 0:
            return True
        page.wait_for_timeout(250)
    return False


def _inspect(page) -> dict:
    """Fired canaries, links to javascript:/data:, the plot's size, typeset math."""
    page.wait_for_timeout(1500)
    typeset = _wait_typeset(page)
    for link in page.query_selector_all("#notebook-container a:not([href^='http']), #notebook a:not([href^='http']), "
                                        "main a:not([href^='http']), button#vector-button"):
        try:  # links and buttons of the submission (javascript: links, handlers) -- not the page's own
            link.click(timeout=500, no_wait_after=True)
        except Exception:
            pass
    page.wait_for_timeout(500)
    return dict(
        pwned=page.evaluate("window.top.__pwned || []"),
        title=page.title(),
        bad_links=page.evaluate("[...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href'))"
                                ".filter(h => /^\\s*(javascript|data|vbscript):/i.test(h))"),
        plot=page.evaluate("Math.max(0, ...[...document.querySelectorAll('img')].filter(i => "
                           "(i.getAttribute('src')||'').startsWith('data:image/png')).map(i => i.naturalWidth))"),
        typeset=typeset,
        scripts=page.evaluate("document.querySelectorAll('script:not([src])').length"),
    )


def test_the_vectors_are_live_without_sanitising(course):
    """Control: plain nbconvert runs the submission's script (so the test below means something)."""
    html = _unsafe_render(course["course"])
    with chromium({CDN: course["mirror"]}) as browser, static_server(html.parent) as base:
        page = browser.context.new_page()
        page.goto(f"{base}/{html.name}")
        found = _inspect(page)
    fired = set(found["pwned"])
    assert {"md-img-onerror", "md-svg-onload", "md-script", "out-html", "out-javascript"} <= fired, found


@pytest.fixture(scope="module")
def formgrader(course):
    port, token = free_port(), "odolib-formgrader-token"
    tmp = course["tmp"]
    env = tool_env(JUPYTER_RUNTIME_DIR=str(tmp / "runtime"), JUPYTER_CONFIG_DIR=str(tmp / "jupyter-config"))
    command = [str(BIN / "jupyter"), "server", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
               f"--ServerApp.token={token}", "--ServerApp.port_retries=0", f"--ServerApp.root_dir={tmp}",
               *(["--allow-root"] if os.geteuid() == 0 else [])]
    with jupyter_server(command, tmp, env, port, token, probe="/formgrader/api/assignments") as base:
        yield base, token


def test_no_script_runs_in_the_formgrader(course, formgrader):
    from nbgrader.api import Gradebook
    base, token = formgrader
    with Gradebook(course["course"].db_url) as gb:
        submission = gb.find_submission_notebook(M00, M00, "attacker").id
    with chromium({CDN: course["mirror"]}) as browser:
        browser.context.set_extra_http_headers({"Authorization": f"token {token}"})
        page = browser.context.new_page()
        page.goto(f"{base}/formgrader/submissions/{submission}")
        page.wait_for_selector("#notebook-container", timeout=30000)
        text = page.inner_text("#notebook-container")
        found = _inspect(page)
        page.screenshot(path=str(artifact("formgrader-sanitized-submission.png")), full_page=False)
        files = {}
        for name in ("evil.html", "evil.svg"):
            response = page.goto(f"{base}/formgrader/submissions/{submission}/{name}")
            files[name] = response.status if response else None
        after = page.evaluate("window.top.__pwned || []")
    assert found["pwned"] == [] and not found["title"].startswith("PWNED"), found
    assert found["bad_links"] == [], found
    assert files == {"evil.html": 404, "evil.svg": 404} and after == [], (files, after)
    assert found["plot"] > 100, "the submission's plot is not shown"
    assert found["typeset"], "MathJax did not typeset the equation"
    assert "My answer, with a picture" in text and "md-img-onerror" in text


def test_no_script_runs_in_the_feedback_and_its_policy_holds(course):
    root = course["course"].root
    html = root / "feedback" / "attacker" / M00 / f"{M00}.html"
    text = html.read_text()
    assert re.search(r'<meta http-equiv="Content-Security-Policy" content="[^"]*default-src \'none\'', text)
    with chromium({CDN: course["mirror"]}) as browser, static_server(html.parent) as base:
        page = browser.context.new_page()
        page.goto(f"{base}/{html.name}")
        found = _inspect(page)
        page.screenshot(path=str(artifact("feedback-sanitized-submission.png")), full_page=False)
        page.evaluate("() => { const s = document.createElement('script'); s.textContent = 'window.__injected = 1';"
                      " document.body.appendChild(s); }")
        injected = page.evaluate("window.__injected || 0")
        mirrored = list(browser.mirrored)
    assert found["pwned"] == [] and not found["title"].startswith("PWNED"), found
    assert found["bad_links"] == [], found
    assert found["plot"] > 100, "the submission's plot is not shown in the feedback"
    assert found["typeset"], f"MathJax did not typeset the equation (requests: {mirrored[:5]})"
    assert injected == 0, "the Content-Security-Policy let an added inline script run"


def test_the_stored_autograded_notebook_is_sanitised(course):
    """The file the formgrader renders carries no script, handler or active content itself:
    markdown and HTML outputs are clean, no output type but text, HTML and images is left."""
    nb = nbformat.read(course["course"].root / "autograded" / "attacker" / M00 / NB, as_version=4)
    html = [c.source for c in nb.cells if c.cell_type != "code"]
    kinds = set()
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            kinds |= set(output.get("data", {}))
            html.append(output.get("data", {}).get("text/html", ""))
    dump = "\n".join(html).lower() + json.dumps(nb.metadata)
    for needle in ("<script", "onerror=", "onload=", "ontoggle=", "<iframe", "<svg", "<form", "<object", "<embed",
                   "<style", "widget-state"):
        assert needle not in dump, needle
    assert not re.search(r"""(href|src|action|data)\s*=\s*["']?\s*(javascript|data:text)""", dump)
    assert kinds <= {"text/plain", "text/html", "image/png", "text/latex"}, kinds
    assert "image/png" in kinds and "md-img-onerror" in dump
    assert not (course["course"].root / "autograded" / "attacker" / M00 / "evil.html").exists()
