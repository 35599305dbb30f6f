"""Test cells verified by the grader, outside the student's kernel.

Plain nbgrader runs a test cell in the student's kernel and scores it by its output: no error
means full marks. Code in the same kernel can therefore fake a pass (rebind ``check``, patch
numpy or the checker, swallow the error, rewrite the kernel's replies). With the course's
configuration, :class:`~odolib.autograde.execute.GradingExecute` runs every test cell that
consists of ``check(...)`` calls (all of the course's) like this instead:

1. :func:`parse_test_cell` reads the calls from the cell's source -- the source nbgrader
   restored from the gradebook, not the student's copy;
2. the grader generates the cases in its own process (:func:`cases_for`): the public
   ("basic") cases as the student ran them; the hidden ones from the instructor's folder
   (``course/hidden/``) with a seed derived from the course secret and the student id, so
   they differ between students and repeat on a regrade; whole-sequence exercises get, in
   both cells, sequences generated from the secret, whose ground truth never leaves the grader
   (:data:`odolib.grading.hidden.GRADED_BASIC`);
3. the inputs go to the kernel as plain data in a request file (:class:`Exchange`, in a folder
   the kernel can read but not write); the kernel's runner (:func:`odolib.grading.remote.serve`)
   calls the student's function on them and writes the outcomes as plain data -- never pickle
   -- into a folder of its own, which the grader reads without following links;
4. the grader judges each outcome against the reference (:func:`odolib.grading.core.evaluate`)
   and writes the cell's output itself (:func:`cell_outputs`): the message in words and, as
   the cell's result, its score -- the weighted share of the cases passed times the cell's
   points (nbgrader's partial credit), 0 if a forbidden shortcut was used.

Whatever the kernel does to itself, a submission earns what its function's outputs earn.
"""

from __future__ import annotations

import ast
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from nbformat.v4 import new_output
from traitlets import Bool, Integer, Unicode
from traitlets.config import LoggingConfigurable

from ..grading import wire
from ..grading.core import CheckResult, ErrorInfo, Exercise, Outcome, evaluate, get_exercise
from ..grading.hidden import GRADED_BASIC, Context, using
from ..grading.remote import outcome_from_plain
from .secret import SECRET_FILE, course_secret

__all__ = ["CheckCall", "TrustedChecks", "Exchange", "parse_test_cell", "cases_for", "cell_outputs",
           "is_test_cell"]

RUNNER = "__import__('odolib.grading.remote', fromlist=['serve']).serve({request!r})"


@dataclass(frozen=True)
class CheckCall:
    """One ``check(exercise, function, cases=..., seed=...)`` of a test cell."""

    exercise: str
    function: str
    groups: tuple[str, ...]
    seed: int | None = None


def _literal(node):
    return ast.literal_eval(node)


def parse_test_cell(source: str) -> list[CheckCall] | None:
    """The check calls of a test cell, or None if the cell holds anything else (then it runs
    in the kernel as nbgrader would run it). Allowed: comments, ``from odolib.grading import
    check``, and ``check("mNN.name", name, cases=..., seed=...)`` with literal arguments."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return None
    calls = []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module == "odolib.grading" and node.level == 0 \
                and all(a.name == "check" and a.asname in (None, "check") for a in node.names):
            continue
        if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)
                and isinstance(node.value.func, ast.Name) and node.value.func.id == "check"):
            return None
        call = node.value
        kw = {k.arg: k.value for k in call.keywords}
        if None in kw or len(call.args) < 2 or not isinstance(call.args[1], ast.Name):
            return None
        try:
            exercise = _literal(call.args[0])
            cases = _literal(kw["cases"]) if "cases" in kw else (
                _literal(call.args[2]) if len(call.args) > 2 else "basic")
            seed = _literal(kw["seed"]) if "seed" in kw else (
                _literal(call.args[3]) if len(call.args) > 3 else None)
        except (ValueError, SyntaxError):
            return None
        groups = (cases,) if isinstance(cases, str) else tuple(cases)
        if not isinstance(exercise, str) or not all(isinstance(g, str) for g in groups) or not groups \
                or not (seed is None or isinstance(seed, int)) or set(kw) - {"cases", "seed", "quiet"}:
            return None
        calls.append(CheckCall(exercise, call.args[1].id, groups, seed))
    return calls or None


def is_test_cell(cell) -> bool:
    """An autograded test cell: a code cell with points that is not an answer cell."""
    meta = cell.get("metadata", {}).get("nbgrader", {}) or {}
    return cell.get("cell_type") == "code" and bool(meta.get("grade")) and not meta.get("solution")


class TrustedChecks(LoggingConfigurable):
    """The grader's settings for test cells it verifies itself (``c.TrustedChecks.*``)."""

    enabled = Bool(True, help="Verify check() test cells in the grader's process (see "
                              "odolib.autograde.trusted); False runs them in the kernel, as plain nbgrader").tag(config=True)
    hidden_cases = Unicode("", help="Folder of the hidden case modules (course/hidden)").tag(config=True)
    secret_file = Unicode("", help="The course secret (created if missing; default: "
                                   f"<course>/{SECRET_FILE})").tag(config=True)
    cache_dir = Unicode("", help="Grader-private cache of generated hidden data (default: "
                                 "<course>/.grading-cache); never mounted into a kernel").tag(config=True)
    variants = Integer(4, help="Hidden sequences per whole-sequence exercise, generated from the "
                               "secret; each student gets one of them").tag(config=True)

    def context(self, student: str, course_root: str | Path) -> Context:
        root = Path(course_root)
        secret = course_secret(Path(self.secret_file) if self.secret_file else root / SECRET_FILE)
        cache = Path(self.cache_dir) if self.cache_dir else root / ".grading-cache"
        return Context(secret=secret, student=student, cache_dir=cache, variants=self.variants)

    def folder(self, course_root: str | Path) -> Path:
        return Path(self.hidden_cases) if self.hidden_cases else Path(course_root) / "hidden"


def cases_for(call: CheckCall, ctx: Context, folder: Path) -> tuple[Exercise, list, str]:
    """The exercise, the cases of the call's groups and their label, generated here: the
    public groups with their public seed, the others from the course secret and the student."""
    ex = get_exercise(call.exercise)
    cases = []
    with using(ctx, folder):
        for group in call.groups:
            if group == "basic" and ex.cases_group(GRADED_BASIC) is not None:
                group = GRADED_BASIC  # whole-sequence exercises: data generated from the secret
            if group == "basic":
                seed = call.seed
            else:
                seed = ctx.student_seed(call.exercise, group, call.seed)
                if seed is None:
                    raise RuntimeError("trusted checks need the course secret")
            cases += ex.cases(group, seed)
    return ex, cases, "+".join(call.groups)


class Exchange:
    """The two folders of requests and results.

    inbox: written by the grader, read-only for the kernel (a read-only mount in the sandbox);
    outbox: written by the kernel; the grader reads it without following links or blocking.
    """

    def __init__(self, inbox: Path, outbox: Path, owned: bool = False):
        self.inbox, self.outbox, self._owned = Path(inbox), Path(outbox), owned
        self._count = 0

    @classmethod
    def temporary(cls) -> "Exchange":
        """A pair of private temporary folders (a kernel without the sandbox, same user)."""
        base = Path(tempfile.mkdtemp(prefix="odolib-exchange-"))
        (base / "in").mkdir()
        (base / "out").mkdir()
        return cls(base / "in", base / "out", owned=True)

    def request(self, ex: Exercise, function: str, cases: list) -> tuple[Path, Path]:
        self._count += 1
        request = self.inbox / f"request-{self._count}.json"
        result = self.outbox / f"result-{self._count}.json"
        for stale in (request, request.with_suffix(".bin")):
            stale.unlink(missing_ok=True)
        payload = {"function": function, "forbidden": ex.forbidden_names, "allowed": list(ex.policy.allowed),
                   "time_limit": float(ex.time_limit), "result": str(result),
                   "cases": [[list(c.args), dict(c.kwargs)] for c in cases]}
        wire.dump(payload, request, records=True)
        return request, result

    def result(self, result: Path, n_cases: int, function: str) -> list[Outcome]:
        """The outcomes the kernel wrote (what cannot be read counts as no result)."""
        try:
            plain = wire.load(result)
        except wire.WireError as exc:
            return [Outcome(error=ErrorInfo("ResultError", ("odolib.ResultError",),
                                            f"your kernel returned no readable result ({exc})"))] * n_cases
        if not isinstance(plain, dict):
            return []
        if plain.get("missing") is True:
            info = ErrorInfo("NameError", ("builtins.NameError", "builtins.Exception"),
                             f"name '{function}' is not defined: run the cell that defines it")
            return [Outcome(error=info)] * n_cases
        outcomes = plain.get("outcomes")
        if not isinstance(outcomes, list):
            return []
        return [outcome_from_plain(o) for o in outcomes[:n_cases]]

    def done(self, request: Path, result: Path) -> None:
        for path in (request, request.with_suffix(".bin")):
            path.unlink(missing_ok=True)
        try:  # the kernel's files: remove without following anything
            fd = os.open(self.outbox, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0))
            try:
                for name in (result.name, result.with_suffix(".bin").name):
                    try:
                        os.unlink(name, dir_fd=fd)
                    except OSError:
                        pass
            finally:
                os.close(fd)
        except OSError:
            pass

    def close(self) -> None:
        if self._owned:
            shutil.rmtree(self.inbox.parent, ignore_errors=True)


def _score_text(score: float) -> str:
    return f"{score:.4f}".rstrip("0").rstrip(".") or "0"


def cell_outputs(results: list[CheckResult], outcomes: list[list[Outcome]], points: float) -> tuple[list, float]:
    """The outputs of a verified test cell and its score: the checks' messages (what a student
    sees in the feedback) on stdout, then the score as the cell's result, which nbgrader reads
    as partial credit. A forbidden shortcut anywhere in the cell scores 0."""
    weight = sum(r.weight_total for r in results)
    earned = sum(r.weight_passed for r in results)
    fraction = 0.0 if any(r.shortcut for r in results) or weight <= 0 else earned / weight
    score = min(points, round(points * fraction, 4))
    parts = []
    for result, outs in zip(results, outcomes):
        text = (result.notes + result.message).strip()
        warned = sorted({w for o in outs for w in o.warnings})
        if warned:
            text += ("\n(Your function raised warnings, which cost nothing: " + "; ".join(warned[:3])
                     + ("; ..." if len(warned) > 3 else "") + ")")
        parts.append(text)
    passed = sum(r.passed for r in results)
    total = sum(r.total + r.not_run for r in results)
    verdict = f"Score: {_score_text(score)} of {points:g} point{'s' if points != 1 else ''}"
    if score < points:
        verdict += f" ({passed} of {total} case{'s' if total != 1 else ''} passed"
        verdict += ", 0 because a forbidden shortcut was used)" if any(r.shortcut for r in results) else ")"
    text = "\n\n".join(parts) + f"\n\n{verdict}.\n"
    return [new_output("stream", name="stdout", text=text),
            new_output("execute_result", data={"text/plain": _score_text(score)}, metadata={},
                       execution_count=None)], score


def evaluate_call(ex: Exercise, call: CheckCall, cases: list, label: str, outcomes: list[Outcome]) -> CheckResult:
    """Judge the outcomes of one call in the grader's process."""
    return evaluate(ex, call.function, cases, outcomes, label)
