"""A submission is shown to people as sanitised HTML: no script from a submission ever runs.

nbgrader's formgrader (on the instructor's authenticated Jupyter origin) and its feedback HTML
render a submitted notebook with nbconvert's ``HTMLExporter``, whose templates insert the HTML
of markdown cells, ``text/html``, ``text/markdown`` and ``image/svg+xml`` outputs, JavaScript
outputs, widget state and cell attachments as they are (nbconvert's ``sanitize_html`` is off by
default, and nbgrader's own templates render markdown without it). A script in a student's
markdown could use the Jupyter REST API as the instructor.

:func:`sanitize_notebook` makes a notebook safe to render with any template:

* **markdown and raw cells** are rendered to HTML here (nbconvert's markdown renderer, so math
  stays for MathJax and tables render), cleaned by the maintained sanitiser ``nh3`` (the Rust
  library ammonia) with an allowlist, and stored back as one raw-HTML block that a template's
  markdown renderer passes through untouched; images of cell attachments become ``data:``
  images;
* **outputs**: ``text/html`` cleaned likewise, ``text/markdown`` rendered and cleaned,
  ``image/svg+xml`` shown as an ``<img>`` of a ``data:`` URL (an SVG loaded as an image runs no
  script), PNG/JPEG/GIF kept if they are base64; plain text, LaTeX, streams and errors are
  escaped by every template; any other type (``application/javascript``, widget views, ...) is
  removed, with a line saying so;
* **metadata**: the widget state of the notebook, and all cell and output metadata but
  nbgrader's, safe tags and image sizes, are dropped; cell ids that are not plain ids are
  replaced.

Kept by the allowlist: text structure (paragraphs, headings, lists, tables, code, quotes),
links to ``http(s)``/``mailto`` (opened with ``rel="noopener noreferrer"``), images of
``data:`` URLs only (no remote image can track the reader). Removed: ``<script>``, ``<style>``,
event handlers, ``javascript:`` and other URLs, ``<iframe>``, ``<object>``, ``<embed>``,
``<form>``, inline ``<svg>`` and ``<math>``, ``style`` attributes (except ``text-align`` in tables),
``id`` attributes without the ``user-content-`` prefix they get (no DOM clobbering).

It runs three times, each enough on its own: as the last autograde preprocessor (the
formgrader renders the autograded file), as a preprocessor of every ``HTMLExporter`` the course
configuration builds (the formgrader's and the feedback's), and in :class:`FeedbackExporter`,
which also puts a Content-Security-Policy into the feedback HTML.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import re

import nh3
from nbconvert.exporters import HTMLExporter
from nbconvert.filters.markdown_mistune import IPythonRenderer, MarkdownWithMath
from nbconvert.preprocessors import Preprocessor
from traitlets import Bool, Unicode

from .testcells import NOTE_MARK

__all__ = ["clean_html", "render_markdown", "sanitize_notebook", "SanitizeSubmission", "FeedbackExporter",
           "MARK", "CSP_MATHJAX"]

#: The class of the blocks this module writes (a second pass leaves them as they are).
MARK = "odolib-sanitized"

TAGS = {"a", "abbr", "b", "blockquote", "br", "caption", "code", "col", "colgroup", "dd", "del", "details",
        "div", "dl", "dt", "em", "figcaption", "figure", "h1", "h2", "h3", "h4", "h5", "h6", "hr", "i", "img",
        "ins", "kbd", "li", "mark", "ol", "p", "pre", "q", "s", "samp", "small", "span", "strong", "sub",
        "summary", "sup", "table", "tbody", "td", "tfoot", "th", "thead", "tr", "tt", "u", "ul", "var"}
ATTRIBUTES = {"*": {"class", "title", "id", "lang", "dir"}, "a": {"href"}, "img": {"src", "alt", "width", "height"},
              "td": {"colspan", "rowspan", "style"}, "th": {"colspan", "rowspan", "style", "scope"},
              "ol": {"start", "type"}, "col": {"span"}, "colgroup": {"span"}}
IMAGE_DATA = re.compile(r"data:image/(png|jpeg|gif|webp|svg\+xml);base64,[A-Za-z0-9+/=\s]*\Z")
SAFE_ID = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")
SAFE_TAG = re.compile(r"[A-Za-z0-9_.:-]{1,64}\Z")
IMAGE_TYPES = ("image/png", "image/jpeg", "image/gif")
#: The MathJax the feedback loads (nbconvert's MathJax 2, pinned: ``latest.js`` would ask the
#: CDN's API for the newest version at run time).
CSP_MATHJAX = "https://cdnjs.cloudflare.com/ajax/libs/mathjax/2.7.7/"


def _attribute_filter(tag: str, attribute: str, value: str) -> str | None:
    if tag == "img" and attribute == "src":
        return value if IMAGE_DATA.match(value) else None
    if attribute == "href":
        low = value.strip().lower()
        return value if low.startswith(("http://", "https://", "mailto:", "#")) else None
    if attribute == "id":
        return value if value.startswith("user-content-") else "user-content-" + value
    if attribute in ("width", "height", "colspan", "rowspan", "start", "span"):
        return value if re.fullmatch(r"\d{1,5}(px|%)?", value.strip()) else None
    return value


def clean_html(html: str) -> str:
    """``html`` with everything outside the allowlist removed (see the module docstring)."""
    return nh3.clean(html, tags=TAGS, attributes=ATTRIBUTES, url_schemes={"http", "https", "mailto", "data"},
                     attribute_filter=_attribute_filter, strip_comments=True,
                     link_rel="noopener noreferrer nofollow", filter_style_properties={"text-align"},
                     clean_content_tags={"script", "style", "template", "noscript", "xmp", "iframe", "noembed",
                                         "noframes", "svg", "math", "object"})


def _block(html: str) -> str:
    """A single-line raw-HTML block: markdown renderers pass it through as it is (a newline
    becomes ``&#10;``, which renders the same, so that no blank line ends the block)."""
    return f'<div class="{MARK}">' + html.replace("\r", "").replace("\n", "&#10;") + "</div>"


def _attachment_images(attachments) -> dict[str, str]:
    out = {}
    for name, bundle in (attachments or {}).items():
        if not isinstance(bundle, dict):
            continue
        for mime in (*IMAGE_TYPES, "image/svg+xml"):
            data = bundle.get(mime)
            if isinstance(data, list):
                data = "".join(data)
            if not isinstance(data, str):
                continue
            if mime == "image/svg+xml" and not _is_base64(data):
                data = base64.b64encode(data.encode()).decode()
            if _is_base64(data):
                out[str(name)] = f"data:{mime};base64,{''.join(data.split())}"
                break
    return out


def render_markdown(source: str, attachments=None) -> str:
    """Markdown (with math, tables and raw HTML) as clean HTML; ``attachment:NAME`` images of
    the cell become ``data:`` images."""
    images = _attachment_images(attachments)

    def attach(match):
        return match.group(1) + images.get(match.group(2), "#") + match.group(3)

    source = re.sub(r"(\]\(\s*)attachment:([^)\s]+)(\s*(?:\"[^\"]*\")?\s*\))", attach, source)
    source = re.sub(r"(src=[\"'])attachment:([^\"']+)([\"'])", attach, source)
    html = MarkdownWithMath(renderer=IPythonRenderer(escape=False, exclude_anchor_links=True)).render(source)
    return clean_html(html)


def _is_base64(text: str) -> bool:
    try:
        base64.b64decode("".join(text.split()), validate=True)
        return True
    except (binascii.Error, ValueError):
        return False


def _text(value) -> str:
    return "".join(value) if isinstance(value, list) else str(value)


def _sanitize_output(output) -> None:
    kind = output.get("output_type")
    if kind in ("stream", "error"):  # text: every template escapes it
        for key in list(output):
            if key not in ("output_type", "name", "text", "ename", "evalue", "traceback"):
                del output[key]
        return
    if kind not in ("display_data", "execute_result", "update_display_data"):
        output.clear()
        output.update({"output_type": "stream", "name": "stdout", "text": "[output removed by the grader]\n"})
        return
    data = output.get("data", {}) or {}
    clean: dict = {}
    removed = []
    for mime, value in data.items():
        if mime == "text/plain" or mime == "text/latex":
            clean[mime] = _text(value)
        elif mime == "text/html":
            html = _text(value)
            clean[mime] = html if _is_clean_block(html) else _block(clean_html(html))
        elif mime == "text/markdown":
            clean["text/html"] = _block(render_markdown(_text(value)))
        elif mime in IMAGE_TYPES:
            text = _text(value)
            if _is_base64(text):
                clean[mime] = "".join(text.split())
            else:
                removed.append(mime)
        elif mime == "image/svg+xml":
            svg = _text(value).encode()
            clean["text/html"] = _block(f'<img src="data:image/svg+xml;base64,{base64.b64encode(svg).decode()}" '
                                        f'alt="SVG image">')
        else:
            removed.append(mime)
    if "text/html" in clean and "image/svg+xml" in data:
        clean.pop("text/plain", None)
    if removed and not clean:
        clean["text/plain"] = f"[output removed by the grader: {', '.join(sorted(removed))} is not shown]"
    metadata = {}
    for mime in IMAGE_TYPES:
        size = (output.get("metadata", {}) or {}).get(mime)
        if mime in clean and isinstance(size, dict):
            kept = {k: v for k, v in size.items() if k in ("width", "height") and isinstance(v, (int, float))}
            if kept:
                metadata[mime] = kept
    output["data"] = clean
    output["metadata"] = metadata
    for key in list(output):
        if key not in ("output_type", "data", "metadata", "execution_count"):
            del output[key]
    if "execution_count" in output and not isinstance(output["execution_count"], (int, type(None))):
        output["execution_count"] = None


def _is_clean_block(html: str) -> bool:
    """A block written by this module and unchanged by cleaning it again."""
    return html.startswith(f'<div class="{MARK}">') and _block(clean_html(_unblock(html))) == html


def _unblock(html: str) -> str:
    inner = html[len(f'<div class="{MARK}">'):-len("</div>")] if html.endswith("</div>") else html
    return inner.replace("&#10;", "\n")


def _sanitize_metadata(cell) -> None:
    meta = cell.get("metadata", {}) or {}
    keep = {}
    nbg = meta.get("nbgrader")
    if isinstance(nbg, dict):
        keep["nbgrader"] = {k: v for k, v in nbg.items()
                            if isinstance(v, (bool, int, float)) or (isinstance(v, str) and (
                                k in ("comment", "cell_type", "checksum") or SAFE_ID.match(v)))}
    tags = meta.get("tags")
    if isinstance(tags, list):
        safe = [t for t in tags if isinstance(t, str) and SAFE_TAG.match(t)]
        if safe:
            keep["tags"] = safe
    for flag in ("deletable", "editable"):
        if isinstance(meta.get(flag), bool):
            keep[flag] = meta[flag]
    note = meta.get(NOTE_MARK)  # the grader's own note on deleted test cells (odolib.autograde.testcells)
    if isinstance(note, list) and all(isinstance(n, str) and SAFE_ID.match(n) for n in note):
        keep[NOTE_MARK] = note
    cell["metadata"] = keep


def sanitize_notebook(nb):
    """Make ``nb`` (an nbformat notebook, changed in place and returned) safe to render as HTML."""
    nb.metadata = {k: v for k, v in (nb.get("metadata") or {}).items()
                   if k in ("kernelspec", "language_info", "nbgrader")}
    seen: set[str] = set()
    for index, cell in enumerate(nb.cells):
        cell_id = cell.get("id")
        if cell_id is not None and (not isinstance(cell_id, str) or not SAFE_ID.match(cell_id) or cell_id in seen):
            cell["id"] = f"cell-{index}"
        if cell.get("id") is not None:
            seen.add(cell["id"])
        _sanitize_metadata(cell)
        kind = cell.get("cell_type")
        if kind == "markdown":
            source = _text(cell.get("source", ""))
            if not _is_clean_block(source):
                cell["source"] = _block(render_markdown(source, cell.get("attachments")))
            cell.pop("attachments", None)
        elif kind == "raw":
            text = _text(cell.get("source", ""))
            cell.clear()
            cell.update({"cell_type": "markdown", "metadata": {}, "id": f"cell-{index}",
                         "source": _block(f"<pre>{nh3.clean_text(text)}</pre>")})
        elif kind == "code":
            if not isinstance(cell.get("source"), (str, list)):
                cell["source"] = ""
            for output in cell.get("outputs", []):
                _sanitize_output(output)
            cell["outputs"] = [o for o in cell.get("outputs", []) if o.get("output_type") != "update_display_data"]
            if not isinstance(cell.get("execution_count"), (int, type(None))):
                cell["execution_count"] = None
    return nb


class SanitizeSubmission(Preprocessor):
    """nbconvert/nbgrader preprocessor: :func:`sanitize_notebook` (see the module docstring)."""

    # nbconvert preprocessors are disabled unless enabled; nbgrader registers this one by name
    enabled = Bool(True).tag(config=True)

    def preprocess(self, nb, resources):
        return sanitize_notebook(nb), resources


class FeedbackExporter(HTMLExporter):
    """The feedback's HTML exporter: the submission sanitised, and a Content-Security-Policy
    in the page that lets only the template's own scripts run -- MathJax from its pinned
    address, the template's inline scripts by their hashes -- and no plugin, frame, form,
    remote image or connection (``c.GenerateFeedback.exporter_class``)."""

    mathjax_url = Unicode(CSP_MATHJAX + "MathJax.js?config=TeX-AMS_CHTML-full,Safe").tag(config=True)

    def from_notebook_node(self, nb, resources=None, **kw):
        import copy

        import nbformat
        empty = nbformat.v4.new_notebook(metadata=copy.deepcopy(dict(nb.get("metadata", {}))))
        template_only, _ = super().from_notebook_node(empty, copy.deepcopy(resources), **kw)
        nb = sanitize_notebook(nb)
        html, resources = super().from_notebook_node(nb, resources, **kw)
        return self.with_policy(html, template_only), resources

    def policy(self, template_html: str) -> str:
        """The CSP that lets the inline scripts of ``template_html`` (the template rendered with
        an empty notebook) run, and no other."""
        hashes = sorted({"'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"
                         for attrs, body in re.findall(r"<script(?![^>]*\bsrc=)([^>]*)>(.*?)</script>",
                                                       template_html, re.S)
                         if "x-mathjax-config" not in attrs})
        scripts = " ".join([CSP_MATHJAX, *hashes, "'unsafe-eval'"])  # MathJax 2 evaluates its config
        return (f"default-src 'none'; script-src {scripts}; style-src 'unsafe-inline' {CSP_MATHJAX}; "
                f"font-src data: {CSP_MATHJAX}; img-src data:; connect-src 'none'; object-src 'none'; "
                f"frame-src 'none'; child-src 'none'; form-action 'none'; base-uri 'none'")

    def with_policy(self, html: str, template_html: str) -> str:
        meta = f'<meta http-equiv="Content-Security-Policy" content="{self.policy(template_html)}">'
        head = re.search(r"<head[^>]*>", html, re.I)
        if head is None:
            return meta + html
        return html[: head.end()] + "\n" + meta + html[head.end():]
