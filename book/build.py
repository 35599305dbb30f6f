"""Build the course book: stage the course's notebooks as book sources, then run Sphinx.

    python book/build.py                # what `make book` runs; the site is _build/html/index.html
    python book/build.py --stage-only   # only write the sources into _build/book_src

Every module present is covered, with no per-module code: ``lectures/*.ipynb`` become part I,
``exercises/*/*.ipynb`` (the nbgrader release, which holds no hidden tests) part II and
``solutions/*/*.ipynb`` part III, the worked solutions, after nbgrader's ``ClearHiddenTests`` has
removed the hidden test regions. Staging adds to each page a banner with its download and
"open in JupyterLab" links, links mentions of other modules ("module m02") to their lectures,
attaches each entry of a lecture's reference list to the course bibliography
(``book/references.bib``) and collects the entries not in it on the bibliography page.

Only files whose content changed are rewritten, so Sphinx re-reads only what changed. Lectures
are executed through the jupyter-cache ``_build/jupyter_cache`` that ``make test`` fills
(``tests/_nbexec.py``): a lecture whose code cells are unchanged is not executed again, unless
its cached run is older than a source file of ``odolib`` (then its outputs could be stale).
"""

from __future__ import annotations

import argparse
import copy
import datetime as dt
import json
import os
import re
import shutil
import sys
import time
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BUILD = REPO / "_build"
CACHE_DIR = BUILD / "jupyter_cache"
STATIC_PAGES = ("index.md", "bibliography.md", "references.bib")
PARTS = ("lectures", "exercises", "solutions")
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".gif", ".svg", ".webp"}
LAB_URL = "http://localhost:8888/lab/tree"  # where `make lab` serves the repository by default


@dataclass
class Page:
    part: str            # "lectures", "exercises" or "solutions"
    source: Path         # the notebook in the repository
    rel: str             # its path relative to the repository root, e.g. "lectures/m00_foundations.ipynb"
    module: str          # e.g. "m00_foundations"
    title: str = ""
    graded: list[str] = field(default_factory=list)

    @property
    def short(self) -> str:
        return self.module.split("_")[0]

    @property
    def docname(self) -> str:
        return self.rel[: -len(".ipynb")]


# ------------------------------------------------------------------------------------------------
# discovery

def discover(repo: Path = REPO) -> list[Page]:
    pages = []
    for path in sorted((repo / "lectures").glob("*.ipynb")):
        pages.append(Page("lectures", path, path.relative_to(repo).as_posix(), path.stem))
    for part in ("exercises", "solutions"):
        for path in sorted((repo / part).glob("*/*.ipynb")):
            if path.parent.name.startswith("."):
                continue
            pages.append(Page(part, path, path.relative_to(repo).as_posix(), path.parent.name))
    for page in pages:
        nb = nbformat.read(page.source, as_version=4)
        page.title = notebook_title(nb) or page.module
        if page.part == "solutions":
            page.title = f"Worked solution · {page.title}"
        if page.part == "solutions":
            page.graded = graded_functions(nb)
    return pages


def notebook_title(nb) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            match = re.search(r"^#\s+(.+?)\s*$", cell.source, re.M)
            if match:
                return match.group(1)
    return ""


def graded_functions(nb) -> list[str]:
    """Names of the functions a student writes: top-level defs in nbgrader solution code cells."""
    names = []
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "code" and meta.get("solution"):
            names += re.findall(r"^def\s+([A-Za-z_]\w*)\s*\(", cell.source, re.M)
    return names


# ------------------------------------------------------------------------------------------------
# the bibliography

def _fold(text: str) -> str:
    text = unicodedata.normalize("NFKD", text)
    text = "".join(ch for ch in text if not unicodedata.combining(ch))
    return re.sub(r"[{}\\*_`\"“”„'’]", "", text).lower()


_STOP = {"with", "from", "that", "this", "their", "based", "using", "into", "over", "under",
         "through", "between", "than", "what", "when", "where", "for", "and", "the"}


def _words(text: str) -> set[str]:
    return {w for w in re.findall(r"[a-z0-9]+", _fold(text)) if len(w) >= 4 and w not in _STOP}


@dataclass
class BibEntry:
    key: str
    year: int | None
    surnames: list[str]
    title_words: set[str]


def load_bibliography(path: Path) -> list[BibEntry]:
    from pybtex.database import parse_file

    data = parse_file(str(path))
    entries = []
    for key, entry in data.entries.items():
        year = re.search(r"\d{4}", entry.fields.get("year", ""))
        surnames = [_fold(" ".join(p.last_names)) for p in entry.persons.get("author", [])]
        surnames = [s for s in surnames if len(s) >= 2]
        entries.append(BibEntry(key, int(year.group()) if year else None, surnames,
                                _words(entry.fields.get("title", ""))))
    return entries


def match_reference(text: str, entries: list[BibEntry]) -> str | None:
    """The key of the bibliography entry a free-text reference describes, or None.

    A match needs the year and either most of a long title or an author's name with some of the
    title (one year off, or no year, is accepted with the author and nearly all of the title:
    editions, conference versions); an entry without a year needs nearly all of its title.
    """
    folded = _fold(text)
    years = {int(y) for y in re.findall(r"\b(1[89]\d\d|20\d\d)\b", folded)}
    words = set(re.findall(r"[a-z0-9]+", folded))
    best, best_score = None, 0.0
    for entry in entries:
        if not entry.title_words:
            continue
        overlap = len(entry.title_words & words) / len(entry.title_words)
        if entry.year is None:  # an undated source (a thesis without a year): the title must match
            if overlap >= 0.9 and overlap + 0.5 > best_score:
                best, best_score = entry.key, overlap + 0.5
            continue
        first = bool(entry.surnames) and all(part in words for part in entry.surnames[0].split())
        author = first or any(part in words for s in entry.surnames for part in s.split() if len(part) >= 3)
        strong_title = overlap >= 0.75 and len(entry.title_words) >= 4
        exact_year = entry.year in years
        near_year = any(abs(entry.year - y) == 1 for y in years)
        ok = (exact_year and (strong_title or (author and overlap >= 0.25))) or \
             (near_year and author and overlap >= 0.7) or (not years and author and overlap >= 0.9)
        score = overlap + (0.5 if first else 0.0) + (0.2 if exact_year else 0.0)
        if ok and score > best_score:
            best, best_score = entry.key, score
    return best


_REF_HEADING = re.compile(r"^#{1,6}\s*(references|bibliography|literature|sources|further reading)\b.*$",
                          re.I | re.M)
_BULLET = re.compile(r"^(\s*)([*+-]|\d+[.)])\s+")


def cite_reference_list(source: str, entries: list[BibEntry]) -> tuple[str, list[str], list[str]]:
    """Append a citation of the course bibliography to every bullet of a reference list.

    Returns the new markdown, the keys cited and the bullets that matched no entry.
    """
    heading = _REF_HEADING.search(source)
    if heading is None:
        return source, [], []
    head, tail = source[: heading.end()], source[heading.end():]
    next_heading = re.search(r"^#{1,6}\s", tail, re.M)
    body, rest = (tail[: next_heading.start()], tail[next_heading.start():]) if next_heading else (tail, "")
    items: list[list[str]] = []
    lines = body.split("\n")
    out_lines: list[str | int] = []
    for line in lines:
        if _BULLET.match(line) and not line.startswith("    "):
            items.append([line])
            out_lines.append(len(items) - 1)
        elif items and line.strip() and line.startswith((" ", "\t")) and out_lines and isinstance(out_lines[-1], int):
            items[-1].append(line)
        else:
            out_lines.append(line)
    keys, unmatched, rendered = [], [], []
    for item in items:
        text = " ".join(part.strip() for part in item)
        key = match_reference(_BULLET.sub("", text), entries)
        if key:
            keys.append(key)
            item = item[:-1] + [item[-1].rstrip() + f" {{cite:p}}`{key}`"]
        else:
            unmatched.append(_BULLET.sub("", text))
        rendered.append("\n".join(item))
    new_body = "\n".join(rendered[x] if isinstance(x, int) else x for x in out_lines)
    return head + new_body + rest, keys, unmatched


# ------------------------------------------------------------------------------------------------
# cross-references between modules

# Text that must not be touched: fenced code, inline code, math, links/images, HTML, headings.
_PROTECTED = re.compile(
    r"(```.*?```|~~~.*?~~~|\$\$.*?\$\$|\$[^$\n]+\$|`[^`\n]+`|!?\[[^\]]*\]\([^)]*\)|<[^>\n]+>|^#{1,6}\s.*?$"
    r"|\{[a-z:]+\}`[^`]*`)", re.S | re.M)
_MODULE = re.compile(r"\b((?:module|modules|lecture)\s+)?(m\d\d)\b(?![\w/.-])")
_CODE_PATH = re.compile(r"^`((lectures|exercises|solutions)/[\w./-]+?)/?`$")


def link_modules(text: str, page: Page, targets: dict[str, str], known: set[str]) -> str:
    """Turn "module m02" (and "m02") into a link to lecture m02 and `lectures/...ipynb` into links.

    targets: short module id -> rel path of its lecture; known: rel paths of every staged page.
    """
    here = Path(page.rel).parent

    def rel(target: str) -> str:
        return Path(os.path.relpath(target, here)).as_posix()

    def prose(segment: str) -> str:
        def repl(m: re.Match) -> str:
            short = m.group(2)
            if short == page.short or short not in targets:
                return m.group(0)
            return f"[{m.group(0)}]({rel(targets[short])})"
        return _MODULE.sub(repl, segment)

    out, last = [], 0
    for m in _PROTECTED.finditer(text):
        out.append(prose(text[last:m.start()]))
        token = m.group(0)
        code = _CODE_PATH.match(token)
        if code:
            path = code.group(1)
            target = path if path.endswith(".ipynb") else next(
                (k for k in sorted(known) if k.startswith(path.rstrip("/") + "/")), None)
            if target in known and target != page.rel:
                token = f"[{token}]({rel(target)})"
        out.append(token)
        last = m.end()
    out.append(prose(text[last:]))
    return "".join(out)


# ------------------------------------------------------------------------------------------------
# the pages

def _admonition(title: str, body: str, cls: str) -> str:
    # a colon fence, so that code fences inside the body stay intact
    return f":::{{admonition}} {title}\n:class: {cls}\n{body}\n:::"


def banner(page: Page, by_part: dict[tuple[str, str], list[Page]]) -> str:
    here = Path(page.rel).parent
    download = Path(os.path.relpath(f"_notebooks/{page.rel}", here)).as_posix()
    name = Path(page.rel).name
    lab = f"[open it in your JupyterLab]({LAB_URL}/{page.rel})"

    def links(part: str, label: str) -> str:
        found = by_part.get((part, page.module), [])
        return ", ".join(f"{{doc}}`{label if len(found) == 1 else p.title} "
                         f"<{Path(os.path.relpath(p.docname, here)).as_posix()}>`" for p in found)

    fetch = (f"{{download}}`Download {name} <{download}>` and run it in Jupyter, or, in a clone of the "
             f"course repository, start `make lab` and {lab} (`{page.rel}`).")
    if page.part == "lectures":
        more = links("exercises", "the graded exercises")
        body = (f"This is the lecture notebook `{page.rel}` with the outputs of a run. {fetch}"
                + (f" Then work through {more}." if more else ""))
        return _admonition("Run this lecture yourself", body, "tip")
    if page.part == "exercises":
        lecture, solution = links("lectures", "the lecture"), links("solutions", "the worked solution")
        body = (f"This is the assignment as students receive it: each graded function is a stub that "
                f"raises `NotImplementedError`, each visible test cell calls the course's checks; the "
                f"hidden tests run only when an instructor grades. {fetch}"
                + (f" Read {lecture} first." if lecture else "")
                + (f" When you are done, compare with {solution}." if solution else ""))
        return _admonition("Exercise", body, "note")
    exercise = links("exercises", "the exercise")
    body = (f"The instructor's version of {exercise or 'the exercise'} with the reference solutions "
            f"and model answers; the hidden tests are removed. Try the exercise first: every "
            f"solution cell is folded, open it when you want to compare. {fetch}")
    return _admonition("Worked solution", body, "warning")


def _strip_markers(source: str) -> str:
    return "\n".join(line for line in source.split("\n")
                     if not re.match(r"^[#=<!\-\s]*(BEGIN|END) (SOLUTION|MARK SCHEME)", line))


def clear_hidden_tests(nb) -> None:
    from nbgrader.preprocessors import ClearHiddenTests

    ClearHiddenTests(enforce_metadata=False).preprocess(nb, {})


def render_notebook(page: Page, targets: dict[str, str], known: set[str],
                    by_part: dict[tuple[str, str], list[Page]], entries: list[BibEntry],
                    unmatched: dict[str, list[Page]]) -> tuple[object, object]:
    """(the page notebook, the downloadable notebook) of one page."""
    nb = nbformat.read(page.source, as_version=4)
    if page.part == "solutions":
        clear_hidden_tests(nb)
        for cell in nb.cells:
            cell.source = _strip_markers(cell.source)
    download = copy.deepcopy(nb)
    if page.part != "lectures":
        nb.metadata["mystnb"] = {"execution_mode": "off"}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "markdown":
            source = link_modules(cell.source, page, targets, known)
            source, _keys, missing = cite_reference_list(source, entries)
            for text in missing:
                unmatched.setdefault(text, []).append(page)
            if page.part == "solutions" and meta.get("solution"):
                source = _admonition("Model answer", source, "dropdown")
            cell.source = source
        elif cell.cell_type == "code" and page.part == "solutions" and meta.get("solution"):
            tags = cell.metadata.setdefault("tags", [])
            if "hide-input" not in tags:
                tags.append("hide-input")
            names = ", ".join(n for n in re.findall(r"^def\s+(\w+)", cell.source, re.M))
            cell.metadata["mystnb"] = {"code_prompt_show": (f"Show the solution: {names}" if names else "Show the solution"),
                                       "code_prompt_hide": "Hide the solution"}
    # the banner goes right under the page title
    first = next((c for c in nb.cells if c.cell_type == "markdown"), None)
    text = banner(page, by_part)
    if first is not None and re.match(r"^#\s", first.source):
        title, _, rest = first.source.partition("\n")
        if page.part == "solutions":
            title = re.sub(r"^#\s+", "# Worked solution · ", title)
        first.source = f"{title}\n\n{text}\n\n{rest}".rstrip() + "\n"
    else:
        nb.cells.insert(0, nbformat.v4.new_markdown_cell(text))
    return nb, download


def syllabus(pages: list[Page]) -> str:
    lectures = {p.module: p for p in pages if p.part == "lectures"}
    modules = sorted({p.module for p in pages})
    rows = ["| module | lecture | exercise | worked solution | graded functions |",
            "|---|---|---|---|---|"]
    for module in modules:
        def doc(part: str) -> str:
            found = [p for p in pages if p.part == part and p.module == module]
            return ", ".join(f"{{doc}}`{'open' if len(found) == 1 else p.title} </{p.docname}>`"
                             for p in found) or "—"
        lecture = lectures.get(module)
        title = (f"{{doc}}`{lecture.title} </{lecture.docname}>`" if lecture else "—")
        graded = list(dict.fromkeys(g for p in pages if p.part == "solutions" and p.module == module
                                    for g in p.graded))
        rows.append(f"| {module.split('_')[0]} | {title} | {doc('exercises')} | {doc('solutions')} | "
                    + ", ".join(f"`{g}`" for g in graded) + " |")
    return "\n".join(rows) + "\n"


def further_references(unmatched: dict[str, list[Page]], out: Path) -> str:
    if not unmatched:
        return ""
    lines = ["## Further references cited in the lectures", "",
             "Entries of the lectures' reference lists that are not (yet) in the course's "
             "BibTeX file `book/references.bib`, as the lectures give them.", ""]
    for text, where in sorted(unmatched.items(), key=lambda kv: _fold(kv[0])):
        cited = ", ".join(sorted({f"{{doc}}`{p.short} </{p.docname}>`" for p in where}))
        lines.append(f"* {text} (cited in {cited})")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------
# staging

def _write(path: Path, data: bytes, written: set[Path]) -> bool:
    written.add(path)
    if path.exists() and path.read_bytes() == data:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return True


def stage(out: Path, repo: Path = REPO) -> dict:
    """Write the book's sources into ``out``; returns a summary (pages, changed files, references)."""
    pages = discover(repo)
    targets = {p.short: p.rel for p in pages if p.part == "lectures"}
    known = {p.rel for p in pages}
    by_part: dict[tuple[str, str], list[Page]] = {}
    for p in pages:
        by_part.setdefault((p.part, p.module), []).append(p)
    entries = load_bibliography(HERE / "references.bib")
    unmatched: dict[str, list[Page]] = {}
    written: set[Path] = set()
    changed = []
    for page in pages:
        nb, download = render_notebook(page, targets, known, by_part, entries, unmatched)
        if _write(out / page.rel, nbformat.writes(nb).encode(), written):
            changed.append(page.rel)
        _write(out / "_notebooks" / page.rel, nbformat.writes(download).encode(), written)
    # images next to the notebooks (figures a lecture shows with markdown)
    for part in PARTS:
        for path in sorted((repo / part).rglob("*")):
            if path.suffix.lower() in IMAGE_SUFFIXES and ".ipynb_checkpoints" not in path.parts:
                _write(out / path.relative_to(repo), path.read_bytes(), written)
    for name in STATIC_PAGES:
        if _write(out / name, (HERE / name).read_bytes(), written):
            changed.append(name)
    generated = {"syllabus.md": syllabus(pages), "further_references.md": further_references(unmatched, out)}
    for name, text in generated.items():
        if _write(out / "_generated" / name, text.encode(), written):
            changed.append(f"_generated/{name}")
    # files of pages that no longer exist (a renamed or removed notebook)
    for path in sorted(out.rglob("*")):
        if path.is_file() and path not in written and path.name not in ("summary.json", "cache_stamps.json") \
                and path.parts[len(out.parts)] in (*PARTS, "_notebooks", "_generated"):
            path.unlink()
            changed.append(f"removed {path.relative_to(out)}")
    summary = {"pages": [p.rel for p in pages], "changed": changed,
               "unmatched_references": sorted(unmatched)}
    _write(out / "_generated" / "summary.json", json.dumps(summary, indent=1).encode(), written)
    return summary


def prune_stale_cache(src: Path, repo: Path = REPO) -> list[str]:
    """Drop the cached runs of staged lectures that are older than the newest odolib source file.

    Their outputs may be stale. The staged notebook is touched so that Sphinx reads, and so
    executes, it again.
    """
    if not (CACHE_DIR / "global.db").exists():
        return []
    from jupyter_cache import get_cache

    newest = max((p.stat().st_mtime for p in (repo / "odolib").rglob("*.py")), default=0.0)
    cache = get_cache(str(CACHE_DIR))
    dropped = []
    for staged in sorted((src / "lectures").glob("*.ipynb")):
        try:
            record = cache.match_cache_notebook(nbformat.read(staged, as_version=4))
        except KeyError:
            continue
        created = record.created
        if created.tzinfo is None:  # jupyter-cache stores naive UTC times
            created = created.replace(tzinfo=dt.timezone.utc)
        if created.timestamp() < newest:
            cache.remove_cache(record.pk)
            staged.touch()
            dropped.append(staged.name)
    return dropped


def cache_stamps(src: Path) -> dict[str, str | None]:
    """For every staged lecture, which cached run (record and time) myst-nb would show."""
    stamps: dict[str, str | None] = {}
    lectures = sorted((src / "lectures").glob("*.ipynb"))
    if not lectures or not (CACHE_DIR / "global.db").exists():
        return {p.name: None for p in lectures}
    from jupyter_cache import get_cache

    cache = get_cache(str(CACHE_DIR))
    for staged in lectures:
        try:
            record = cache.match_cache_notebook(nbformat.read(staged, as_version=4))
            stamps[staged.name] = f"{record.pk}@{record.created.isoformat()}"
        except KeyError:
            stamps[staged.name] = None
    return stamps


def refresh_outdated(src: Path) -> list[str]:
    """Touch the staged lectures whose cached run changed since the last build (e.g. `make test`
    executed them again): their sources are unchanged, so Sphinx would otherwise keep the old page."""
    saved = src / "_generated" / "cache_stamps.json"
    old = json.loads(saved.read_text()) if saved.exists() else {}
    touched = []
    for name, stamp in cache_stamps(src).items():
        if old.get(name, "missing") != stamp:
            (src / "lectures" / name).touch()
            touched.append(name)
    return touched


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", type=Path, default=BUILD / "book_src", help="staged sources")
    parser.add_argument("--html", type=Path, default=BUILD / "html", help="the site")
    parser.add_argument("--stage-only", action="store_true")
    parser.add_argument("--keep-stale-cache", action="store_true",
                        help="reuse cached lecture runs even if odolib changed since")
    parser.add_argument("sphinx_args", nargs="*", help="extra sphinx-build options (after --)")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    summary = stage(args.src)
    staged = time.perf_counter() - start
    print(f"[book] staged {len(summary['pages'])} notebooks into {args.src} in {staged:.1f} s; "
          f"changed: {', '.join(summary['changed']) or 'nothing'}")
    if summary["unmatched_references"]:
        print(f"[book] {len(summary['unmatched_references'])} reference(s) of the lectures are not in "
              f"book/references.bib (listed under 'Further references'):")
        for text in summary["unmatched_references"]:
            print(f"         - {text[:110]}")
    if args.stage_only:
        return 0
    if not args.keep_stale_cache:
        dropped = prune_stale_cache(args.src)
        if dropped:
            print(f"[book] odolib changed since these lectures were executed, running them again: "
                  f"{', '.join(dropped)}")
    refreshed = refresh_outdated(args.src)
    if refreshed:
        print(f"[book] new runs in the execution cache, re-rendering: {', '.join(refreshed)}")
    from sphinx.cmd.build import build_main

    start = time.perf_counter()
    code = build_main(["-b", "html", "-c", str(HERE), "-q", str(args.src), str(args.html), *args.sphinx_args])
    if code == 0:
        (args.src / "_generated" / "cache_stamps.json").write_text(json.dumps(cache_stamps(args.src), indent=1))
    print(f"[book] sphinx-build {'finished' if code == 0 else 'FAILED'} in {time.perf_counter() - start:.1f} s: "
          f"{args.html / 'index.html'}")
    return code


if __name__ == "__main__":
    sys.exit(main())
