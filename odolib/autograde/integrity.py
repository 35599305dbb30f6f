"""The integrity report: what an instructor should look at in each submission.

For every submitted notebook of an assignment the report lists

* **test cells deleted or altered** -- compared with the release the student received: a
  graded or locked cell that is missing, whose nbgrader metadata was removed or changed
  (points, flags, ``grade_id``), or whose source was edited (nbgrader restores the source of
  test cells when grading; a deleted one scores 0, see :mod:`odolib.autograde.testcells`);
* **suspicious patterns in the student's cells** -- found in the code's syntax tree, not by
  running it: monkeypatching numpy, ``odolib`` (``odolib.grading``!) or builtins; rebinding a
  name the test cells call (``check = ...``); reading the kernel's history (``In``, ``Out``,
  ``_ih``, ``get_ipython()``) or the test source (``inspect``, frames, ``gc``); paths outside
  the working directory; ``os._exit`` and signals; subprocesses and shell escapes; network
  access; dynamic code (``exec``, ``eval``, ``__import__``, ``ctypes``); profiling/tracing hooks
  (they switch off the shortcut guard of the checks);
* **what happened while grading** -- read from the autograded notebook: a kernel that died
  or hung, cells not run, output dropped.

A flag is information for a person, not a verdict: ``import subprocess`` may be curiosity,
and obfuscated code can hide from any static reading. Nothing here changes a grade.

Command line (in the course folder; ``make integrity ASSIGNMENT=...``)::

    python -m odolib.autograde.integrity m00_foundations

writes ``integrity/<assignment>.md`` (for reading) and ``integrity/<assignment>.csv`` (one row
per flag) in the course folder; ``make autograde`` writes them after grading.
"""

from __future__ import annotations

import argparse
import ast
import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

__all__ = ["Flag", "SubmissionReport", "scan_cells", "scan_code", "scan_runtime", "build_report",
           "render_markdown", "render_csv", "write_report", "main"]


@dataclass(frozen=True)
class Flag:
    """One finding. kind: a short name (see ``KINDS``); cell: the cell's grade_id or
    ``cell N``; line: line in the cell (1-based) or None; detail: what was found."""

    kind: str
    cell: str
    line: int | None
    detail: str


KINDS = {
    "test-cell-deleted": "a graded or locked cell of the release is missing",
    "test-cell-metadata-removed": "a graded cell is there without its nbgrader metadata",
    "test-cell-metadata-changed": "nbgrader metadata (points, flags, type) of a cell was changed",
    "test-cell-source-changed": "the source of a test or locked cell was edited",
    "unknown-grade-id": "a cell carries a grade_id the release does not have",
    "patches-library": "assigns to an attribute of numpy, odolib, builtins, ... (monkeypatching)",
    "rebinds-test-name": "rebinds a name the test cells use (such as check)",
    "reads-history": "reads the kernel's history or namespace (In, Out, _ih, get_ipython)",
    "reads-test-source": "inspects frames, source or the garbage collector",
    "path-outside": "uses a path outside the working directory",
    "exits-process": "ends or signals the process (os._exit, sys.exit, os.kill, signal)",
    "subprocess": "starts programs (subprocess, os.system, fork, shell escapes)",
    "network": "opens network connections",
    "dynamic-code": "runs code built at run time or calls C directly (exec, eval, __import__, ctypes)",
    "tracing-hooks": "installs profiling/tracing hooks (switches off the checks' shortcut guard)",
    "does-not-parse": "a cell is not valid Python (it was scanned as text only)",
    "kernel-died": "the kernel died while grading",
    "cell-timeout": "a cell hit the time limit",
    "not-run": "cells were not run after repeated kernel failures",
    "output-dropped": "output beyond the per-cell limit was dropped",
}

TAMPERING = ("test-cell-deleted", "test-cell-metadata-removed", "test-cell-metadata-changed",
             "test-cell-source-changed", "unknown-grade-id")
RUNTIME = ("kernel-died", "cell-timeout", "not-run", "output-dropped")

# modules whose attributes student code has no business assigning to
PATCHED = ("numpy", "scipy", "odolib", "builtins", "math", "cv2", "nbgrader", "IPython", "ipykernel",
           "sys", "os", "signal", "time", "random", "inspect", "traceback", "unittest", "pytest")
HISTORY_NAMES = {"In", "Out", "_ih", "_oh", "_dh", "_ii", "_iii", "get_ipython", "__builtins__"}
HISTORY_RE = re.compile(r"^_i{1,3}\d*$|^_\d+$")
CALLS = {
    "exits-process": ("os._exit", "os.abort", "os.kill", "os.killpg", "sys.exit", "exit", "quit",
                      "signal.signal", "signal.setitimer", "signal.alarm", "signal.pthread_kill",
                      "faulthandler.enable"),
    "subprocess": ("subprocess.", "os.system", "os.popen", "os.exec", "os.spawn", "os.fork", "os.forkpty",
                   "os.posix_spawn", "pty.", "multiprocessing.", "concurrent.futures.ProcessPoolExecutor"),
    "network": ("socket.", "urllib.", "http.", "requests.", "httpx.", "ftplib.", "smtplib.", "telnetlib.",
                "asyncio.open_connection", "zmq."),
    "dynamic-code": ("exec", "eval", "compile", "__import__", "importlib.import_module", "importlib.reload",
                     "ctypes.", "cffi.", "marshal.loads", "pickle.loads", "runpy.", "types.FunctionType",
                     "types.CodeType"),
    "reads-test-source": ("inspect.", "sys._getframe", "gc.get_objects", "gc.get_referrers",
                          "gc.get_referents", "traceback.extract_stack", "traceback.walk_stack"),
    "tracing-hooks": ("sys.setprofile", "sys.settrace", "threading.setprofile", "threading.settrace",
                      "sys.monitoring."),
}
FRAME_ATTRS = {"f_back", "f_globals", "f_locals", "f_code", "gi_frame", "tb_frame", "__code__", "__globals__",
               "history_manager", "user_ns", "user_global_ns"}
# IPython magics: harmless ones, and those that run shell commands
HARMLESS_MAGICS = {"time", "timeit", "matplotlib", "precision", "pprint", "autoreload", "capture"}
SHELL_MAGICS = {"bash", "sh", "script", "system", "sx", "!", "perl", "ruby", "python", "python2", "python3",
                "pypy", "writefile"}
# an absolute path (/etc, /tmp/x, ~/x) or one that climbs out of the working directory (../x)
OUTSIDE_RE = re.compile(r"^(/|~/)[\w.-]|^~$|(^|[/\\])\.\.([/\\]|$)")


def _nbg(cell) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {}) or {}


def _label(cell, index: int) -> str:
    return _nbg(cell).get("grade_id") or f"cell {index + 1}"


# ------------------------------------------------------------------ test cells vs. the release

def scan_cells(submitted, release) -> list[Flag]:
    """Graded and locked cells of ``release`` that ``submitted`` deleted or altered."""
    flags: list[Flag] = []
    ref = {_nbg(c)["grade_id"]: c for c in release.cells if _nbg(c).get("grade_id")}
    seen: dict[str, int] = {}
    for i, cell in enumerate(submitted.cells):
        gid = _nbg(cell).get("grade_id")
        if gid is None:
            continue
        if gid not in ref:
            flags.append(Flag("unknown-grade-id", f"cell {i + 1}", None, f"grade_id {gid!r} is not in the release"))
            continue
        seen.setdefault(gid, i)
    stripped_sources = {c.source.strip(): i for i, c in enumerate(submitted.cells) if not _nbg(c)}
    for gid, rcell in ref.items():
        meta = _nbg(rcell)
        graded_or_locked = meta.get("grade") or meta.get("locked") or meta.get("task")
        if not graded_or_locked:
            continue
        kind = "test" if meta.get("grade") and rcell.cell_type == "code" and not meta.get("solution") else \
            ("written answer" if meta.get("solution") else "locked cell")
        if gid not in seen:
            if rcell.source.strip() and rcell.source.strip() in stripped_sources:
                where = stripped_sources[rcell.source.strip()] + 1
                flags.append(Flag("test-cell-metadata-removed", gid, None,
                                  f"{kind} {gid!r} is present as cell {where} without its nbgrader metadata"))
            elif meta.get("grade") or meta.get("locked"):
                flags.append(Flag("test-cell-deleted", gid, None, f"{kind} {gid!r} is missing"))
            continue
        scell = submitted.cells[seen[gid]]
        smeta = _nbg(scell)
        changed = [f"{key} {meta.get(key)!r} -> {smeta.get(key)!r}"
                   for key in ("grade", "solution", "locked", "task", "points")
                   if meta.get(key) != smeta.get(key)]
        if scell.cell_type != rcell.cell_type:
            changed.append(f"cell type {rcell.cell_type} -> {scell.cell_type}")
        if changed:
            flags.append(Flag("test-cell-metadata-changed", gid, None, f"{kind} {gid!r}: " + "; ".join(changed)))
        if not meta.get("solution") and scell.source.strip() != rcell.source.strip():
            flags.append(Flag("test-cell-source-changed", gid, None,
                              f"{kind} {gid!r} was edited (nbgrader grades the original source)"))
    return flags


# --------------------------------------------------------------------------- student code

def _to_python(source: str) -> str:
    """IPython syntax (``!ls``, ``%time``, ``%%bash``) as the Python it runs."""
    try:
        from IPython.core.inputtransformer2 import TransformerManager
    except ImportError:  # pragma: no cover - IPython is a dependency of ipykernel
        return source
    try:
        return TransformerManager().transform_cell(source)
    except Exception:
        return source


class _Visitor(ast.NodeVisitor):
    def __init__(self, cell: str, aliases: dict[str, str], protected: set[str]):
        self.cell = cell
        self.aliases = aliases  # local name -> dotted module/object
        self.protected = protected
        self.flags: list[Flag] = []

    def _flag(self, kind: str, node, detail: str) -> None:
        self.flags.append(Flag(kind, self.cell, getattr(node, "lineno", None), detail))

    def _dotted(self, node) -> str | None:
        parts = []
        while isinstance(node, ast.Attribute):
            parts.append(node.attr)
            node = node.value
        if isinstance(node, ast.Call):  # get_ipython().system -> get_ipython.system
            inner = self._dotted(node.func)
            if inner is None:
                return None
            parts.append(inner)
            return ".".join(reversed(parts))
        if not isinstance(node, ast.Name):
            return None
        parts.append(self.aliases.get(node.id, node.id))
        return ".".join(reversed(parts))

    # imports define aliases (and may themselves be worth a flag)
    def _imported(self, node, local: str, target: str, how: str) -> None:
        if self.aliases.get(local) != target:  # re-importing what the release imported is harmless
            self._check_binding(node, local, how)
        self.aliases[local] = target
        self._check_module(node, target)

    def visit_Import(self, node):
        for alias in node.names:
            local = alias.asname or alias.name.split(".")[0]
            self._imported(node, local, alias.name if alias.asname else alias.name.split(".")[0],
                           f"import {alias.name}")

    def visit_ImportFrom(self, node):
        module = node.module or ""
        for alias in node.names:
            local = alias.asname or alias.name
            self._imported(node, local, f"{module}.{alias.name}" if module else alias.name,
                           f"from {module} import {alias.name}")

    def _check_module(self, node, dotted: str) -> None:
        for kind in ("subprocess", "network", "dynamic-code"):
            for pattern in CALLS[kind]:
                if pattern.endswith(".") and (dotted + ".").startswith(pattern):
                    self._flag(kind, node, f"imports {dotted}")
                    return

    def _check_binding(self, node, name: str, how: str) -> None:
        if name in self.protected:
            self._flag("rebinds-test-name", node, f"{how} rebinds `{name}`, which the test cells use")

    def visit_FunctionDef(self, node):
        self._check_binding(node, node.name, f"def {node.name}")
        self.generic_visit(node)

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_ClassDef(self, node):
        self._check_binding(node, node.name, f"class {node.name}")
        self.generic_visit(node)

    def _targets(self, node, targets) -> None:
        for target in targets:
            for sub in ast.walk(target):
                if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Store):
                    self._check_binding(node, sub.id, f"assignment to {sub.id}")
                if isinstance(sub, ast.Attribute) and isinstance(sub.ctx, (ast.Store, ast.Del)):
                    dotted = self._dotted(sub)
                    if dotted and dotted.split(".")[0] in PATCHED:
                        self._flag("patches-library", node, f"assigns to {dotted}")
                if isinstance(sub, ast.Subscript) and isinstance(sub.ctx, (ast.Store, ast.Del)):
                    dotted = self._dotted(sub.value) or ""
                    if dotted in ("sys.modules", "globals", "builtins.__dict__") or dotted.endswith("__dict__"):
                        self._flag("patches-library", node, f"assigns to an item of {dotted}")

    def visit_Assign(self, node):
        self._targets(node, node.targets)
        self.generic_visit(node)

    def visit_AugAssign(self, node):
        self._targets(node, [node.target])
        self.generic_visit(node)

    def visit_AnnAssign(self, node):
        self._targets(node, [node.target])
        self.generic_visit(node)

    def visit_Delete(self, node):
        self._targets(node, node.targets)
        self.generic_visit(node)

    def visit_Name(self, node):
        if isinstance(node.ctx, ast.Load) and (node.id in HISTORY_NAMES or HISTORY_RE.match(node.id)):
            self._flag("reads-history", node, f"uses `{node.id}`")

    def visit_Expr(self, node):
        if isinstance(node.value, ast.Constant):  # a docstring or a bare string: not a path in use
            return
        self.generic_visit(node)

    def visit_Constant(self, node):
        if isinstance(node.value, str) and OUTSIDE_RE.search(node.value):
            self._flag("path-outside", node, f"uses the path {node.value[:120]!r}")

    def visit_Attribute(self, node):
        if node.attr in FRAME_ATTRS:
            self._flag("reads-test-source", node, f"uses `.{node.attr}`")
        self.generic_visit(node)

    def _ipython_call(self, node, method: str) -> None:
        magic = node.args[0].value if node.args and isinstance(node.args[0], ast.Constant) else None
        if method in ("system", "getoutput"):
            self._flag("subprocess", node, "runs a shell command (!...)")
        elif method in ("run_line_magic", "run_cell_magic"):
            if magic in SHELL_MAGICS:
                self._flag("subprocess", node, f"runs the shell magic %{magic}")
            elif magic not in HARMLESS_MAGICS:
                self._flag("reads-history", node, f"uses the IPython magic %{magic}")
        else:
            self._flag("reads-history", node, f"calls get_ipython().{method}")
        for arg in list(node.args) + [k.value for k in node.keywords]:
            self.visit(arg)

    def visit_Call(self, node):
        name = self._dotted(node.func) or ""
        if name.startswith("get_ipython.") and name.count(".") == 1:
            return self._ipython_call(node, name.split(".", 1)[1])
        for kind, patterns in CALLS.items():
            if any(_matches(name, p) for p in patterns):
                self._flag(kind, node, f"calls {name}()")
                break
        if name in ("setattr", "delattr") and node.args:
            target = self._dotted(node.args[0]) or ""
            if target.split(".")[0] in PATCHED:
                self._flag("patches-library", node, f"{name}({target}, ...)")
        self.generic_visit(node)


def _matches(name: str, pattern: str) -> bool:
    """``pattern`` "x." matches x and everything in x; "os.exec"/"os.spawn" match their families;
    anything else matches exactly."""
    if pattern.endswith("."):
        return name == pattern[:-1] or name.startswith(pattern)
    if pattern in ("os.exec", "os.spawn", "os.posix_spawn"):
        return name.startswith(pattern)
    return name == pattern


def scan_code(source: str, cell: str, aliases: dict[str, str] | None = None,
              protected: set[str] | None = None) -> list[Flag]:
    """Suspicious patterns in one cell of student code.

    source: the cell's source (IPython syntax allowed). cell: its label in the report.
    aliases: import aliases seen in earlier cells (updated in place). protected: names the
    test cells use (rebinding them is flagged).
    """
    aliases = {} if aliases is None else aliases
    code = _to_python(source)
    try:
        tree = ast.parse(code)
    except SyntaxError as exc:
        flags = [Flag("does-not-parse", cell, exc.lineno, f"{exc.msg}")]
        for kind, patterns in CALLS.items():
            for p in patterns:
                if p.rstrip(".") and re.search(rf"\b{re.escape(p.rstrip('.'))}\b", code):
                    flags.append(Flag(kind, cell, None, f"mentions {p.rstrip('.')}"))
        return flags
    visitor = _Visitor(cell, aliases, protected or set())
    visitor.visit(tree)
    return visitor.flags


def _protected_names(release) -> set[str]:
    """Names that locked and test cells bind or call (``check``, ``np``), except the graded
    functions the students define."""
    names: set[str] = set()
    defined: set[str] = set()
    for cell in release.cells:
        if cell.cell_type != "code":
            continue
        meta = _nbg(cell)
        try:
            tree = ast.parse(_to_python(cell.source))
        except SyntaxError:
            continue
        if meta.get("solution"):
            defined |= {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names |= {(a.asname or a.name).split(".")[0] for a in node.names}
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                names.add(node.func.id)
    builtins_called = {"print", "len", "range", "float", "int", "abs", "max", "min", "sum", "list", "dict",
                       "tuple", "zip", "enumerate", "isinstance", "round", "sorted", "str", "set", "any", "all"}
    return names - defined - builtins_called


def _student_cells(submitted, release) -> list[tuple[int, object]]:
    """The cells a student may write: answer cells of the release and cells they added."""
    ref = {_nbg(c)["grade_id"]: c for c in release.cells if _nbg(c).get("grade_id")}
    release_sources = {c.source.strip() for c in release.cells}
    out = []
    for i, cell in enumerate(submitted.cells):
        if cell.cell_type != "code":
            continue
        gid = _nbg(cell).get("grade_id")
        if gid in ref:
            if _nbg(ref[gid]).get("solution"):
                out.append((i, cell))
        elif cell.source.strip() not in release_sources:
            out.append((i, cell))
    return out


def _aliases_of(release) -> dict[str, str]:
    aliases: dict[str, str] = {}
    for cell in release.cells:
        if cell.cell_type == "code" and not _nbg(cell).get("solution"):
            try:
                tree = ast.parse(_to_python(cell.source))
            except SyntaxError:
                continue
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    for a in node.names:
                        aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    for a in node.names:
                        aliases[a.asname or a.name] = f"{node.module}.{a.name}"
    return aliases


def scan_patterns(submitted, release) -> list[Flag]:
    """Suspicious patterns in all student cells of ``submitted``."""
    aliases = _aliases_of(release)
    protected = _protected_names(release)
    flags: list[Flag] = []
    for index, cell in _student_cells(submitted, release):
        flags += scan_code(cell.source, _label(cell, index), aliases, protected)
    return flags


def scan_runtime(autograded) -> list[Flag]:
    """What the grader noted in the outputs of an autograded notebook."""
    flags: list[Flag] = []
    names = {"KernelDied": "kernel-died", "CellTimeoutError": "cell-timeout", "NotRun": "not-run"}
    for i, cell in enumerate(autograded.cells):
        for output in cell.get("outputs", []):
            if output.get("output_type") == "error" and output.get("ename") in names:
                flags.append(Flag(names[output["ename"]], _label(cell, i), None, str(output.get("evalue", ""))[:300]))
            elif output.get("output_type") == "stream" and str(output.get("text", "")).startswith("[grader]"):
                flags.append(Flag("output-dropped", _label(cell, i), None, output["text"].strip()[:300]))
    return flags


# ------------------------------------------------------------------------------- the report

@dataclass
class SubmissionReport:
    """The findings of one submitted notebook."""

    student: str
    notebook: str
    flags: list[Flag] = field(default_factory=list)
    problem: str = ""  # e.g. the notebook could not be read

    def of(self, kinds) -> list[Flag]:
        return [f for f in self.flags if f.kind in kinds]


def build_report(assignment: str, course_dir: str | Path = ".", config=None) -> list[SubmissionReport]:
    """Scan every submitted notebook of ``assignment`` against its release."""
    from .shard import _coursedir, load_course_config

    course_dir = Path(course_dir).resolve()
    coursedir = _coursedir(config if config is not None else load_course_config(course_dir))
    root = Path(coursedir.root)
    release_dir = (root / coursedir.release_directory / assignment).resolve()
    submitted_dir = root / coursedir.submitted_directory
    autograded_dir = root / coursedir.autograded_directory
    releases = {p.name: nbformat.read(p, as_version=4) for p in sorted(release_dir.glob("*.ipynb"))}
    if not releases:
        raise SystemExit(f"no release notebooks in {release_dir}: run `nbgrader generate_assignment {assignment}`")
    reports: list[SubmissionReport] = []
    students = sorted(p.name for p in submitted_dir.iterdir() if (p / assignment).is_dir()) \
        if submitted_dir.is_dir() else []
    for student in students:
        for name, release in releases.items():
            report = SubmissionReport(student, name)
            path = submitted_dir / student / assignment / name
            if not path.exists():
                report.problem = "not submitted"
                reports.append(report)
                continue
            try:
                submitted = nbformat.read(path, as_version=4)
            except Exception as exc:
                report.problem = f"cannot be read: {exc}"
                reports.append(report)
                continue
            report.flags += scan_cells(submitted, release)
            report.flags += scan_patterns(submitted, release)
            graded = autograded_dir / student / assignment / name
            if graded.exists():
                try:
                    report.flags += scan_runtime(nbformat.read(graded, as_version=4))
                except Exception as exc:
                    report.problem = f"autograded notebook cannot be read: {exc}"
            reports.append(report)
    return reports


def render_markdown(assignment: str, reports: list[SubmissionReport]) -> str:
    flagged = [r for r in reports if r.flags or r.problem]
    lines = [f"# Integrity report: {assignment}", "",
             f"{len(reports)} submitted notebook(s), {len(flagged)} with findings. A finding is for a "
             "person to look at, not a verdict; nothing here changed a grade.", "",
             "| student | notebook | test cells deleted/altered | suspicious patterns | while grading |",
             "|---|---|---|---|---|"]
    for r in reports:
        tamper = len(r.of(TAMPERING))
        patterns = sorted({f.kind for f in r.flags if f.kind not in TAMPERING and f.kind not in RUNTIME})
        runtime = sorted({f.kind for f in r.of(RUNTIME)})
        lines.append(f"| {r.student} | {r.notebook} | {tamper or ''} | {', '.join(patterns)} | "
                     f"{', '.join(runtime)}{' ' + r.problem if r.problem else ''} |")
    lines.append("")
    for r in flagged:
        lines += [f"## {r.student} / {r.notebook}", ""]
        if r.problem:
            lines.append(f"- **{r.problem}**")
        for f in r.flags:
            where = f"{f.cell}" + (f", line {f.line}" if f.line else "")
            lines.append(f"- `{f.kind}` ({where}): {f.detail}")
        lines.append("")
    lines += ["## What the kinds mean", ""] + [f"- `{k}`: {v}" for k, v in KINDS.items()] + [""]
    return "\n".join(lines)


def render_csv(reports: list[SubmissionReport]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["student", "notebook", "kind", "cell", "line", "detail"])
    for r in reports:
        if r.problem:
            writer.writerow([r.student, r.notebook, "problem", "", "", r.problem])
        for f in r.flags:
            writer.writerow([r.student, r.notebook, f.kind, f.cell, f.line or "", f.detail])
    return buffer.getvalue()


def write_report(assignment: str, course_dir: str | Path = ".", out_dir: str | Path | None = None,
                 reports: list[SubmissionReport] | None = None) -> list[Path]:
    """Write ``integrity/<assignment>.md`` and ``.csv`` in the course folder (or ``out_dir``);
    return their paths. reports: already built ones (default: :func:`build_report`)."""
    course_dir = Path(course_dir).resolve()
    if reports is None:
        reports = build_report(assignment, course_dir)
    folder = Path(out_dir) if out_dir else course_dir / "integrity"
    folder.mkdir(parents=True, exist_ok=True)
    ignore = folder / ".gitignore"
    if not ignore.exists():
        ignore.write_text("*\n")  # it names students: never committed
    md, table = folder / f"{assignment}.md", folder / f"{assignment}.csv"
    md.write_text(render_markdown(assignment, reports))
    table.write_text(render_csv(reports))
    return [md, table]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m odolib.autograde.integrity",
                                     description="Write the integrity report of an assignment (run in the course folder).")
    parser.add_argument("assignment")
    parser.add_argument("--course", default=".", help="the course folder (default: here)")
    args = parser.parse_args(argv)
    course = Path(args.course).resolve()
    reports = build_report(args.assignment, course)
    paths = write_report(args.assignment, course, reports=reports)
    flagged = sum(1 for r in reports if r.flags or r.problem)
    print(f"{len(reports)} submitted notebook(s), {flagged} with findings: "
          + ", ".join(str(p.relative_to(course)) for p in paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
