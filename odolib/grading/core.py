"""Checking a student's function against the reference implementation.

An :class:`Exercise` is registered under an id such as ``"m02.umeyama"``. It knows

* its **reference** implementation (in ``odolib``),
* **case groups**: functions of a random generator that return the cases of a group. The
  ``"basic"`` cases are public (the visible test cells run them); the hidden groups are not part
  of the installed package: they live with the instructor (``course/hidden/``, loaded by
  :mod:`odolib.grading.hidden` where that folder exists),
* how to **compare** a result with the expected one (tolerances, angles modulo 2π, ...),
* the **known mistakes** of the exercise (a wrong implementation or a predicate, and the sentence
  that explains it), used to say what is probably wrong,
* its **shortcut policy** (:mod:`odolib.grading.policy`): what may not do its job.

Checking is three steps, kept apart so that the grader can run the middle one in the student's
kernel and the others in its own process (:mod:`odolib.autograde.trusted`):

1. the cases are generated (:meth:`Exercise.cases`);
2. the student's function is called on each, under the shortcut guard and within the check's
   time budget (:func:`call_student`), giving an :class:`Outcome` of plain data;
3. each outcome is judged against the reference (:func:`judge`) and the verdicts are summed up
   (:func:`evaluate`): a :class:`CheckResult` with the message in words and the score (the
   weighted share of the cases passed; 0 when a shortcut was used).

:func:`check` does all three in the student's kernel (the visible tests) and raises an
``AssertionError`` whose message describes the first failing case in words, expected vs got,
and the probable cause.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import inspect
import io
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from .compare import compare_arrays, describe
from .guard import Forbidden, ShortcutUsed, guard, resolve
from .limits import Budget, CheckTimeout
from .policy import Policy

__all__ = ["Case", "CheckFailed", "Mistake", "Exercise", "CheckResult", "ErrorInfo", "Outcome", "register",
           "get_exercise", "check", "exercise_ids", "call_student", "judge", "evaluate", "run_local"]


@dataclass
class Case:
    """One call of the function under test.

    description: the case in words, shown when it fails ("a half turn, theta = pi").
    args, kwargs: the arguments (deep-copied before each call).
    expected: the expected result; if omitted it is computed with the reference implementation.
    verify: alternatively a function ``verify(got) -> problem or None`` for cases with more than
        one right answer (e.g. roll and yaw at gimbal lock).
    raises: the exception type the function must raise for this (invalid) input.
    compare: a comparer for this case only (default: the exercise's).
    hint: a sentence shown with a failure instead of the diagnosed mistake.
    weight: the case's share of the test cell's points (default 1; see :class:`CheckResult`).
    rule: the words of the stub's docstring that state the behaviour this case checks (every
        case with ``raises`` has one; a test holds the docstrings to them).
    """

    description: str
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    expected: Any = None
    verify: Callable[[Any], str | None] | None = None
    raises: type[BaseException] | None = None
    compare: Callable[[Any, Any], str | None] | None = None
    hint: str | None = None
    weight: float = 1.0
    rule: str | None = None


@dataclass
class Mistake:
    """A known mistake: ``wrong`` computes what the mistaken function returns for the case's
    arguments, or ``detect(got, expected, case)`` recognises it; ``message`` explains it."""

    message: str
    wrong: Callable[..., Any] | None = None
    detect: Callable[[Any, Any, Case], bool] | None = None


@dataclass
class Exercise:
    """A graded function and everything needed to check it (see the module docstring).

    policy: the shortcut policy (modules, jobs, functions, allowed); ``shortcuts`` adds single
    dotted names to it (modules or callables).
    """

    id: str
    function: str
    reference: Callable[..., Any]
    groups: dict[str, Callable[[np.random.Generator], list[Case]]]
    compare: Callable[[Any, Any], str | None] = compare_arrays
    mistakes: list[Mistake] = field(default_factory=list)
    shortcuts: list[str] = field(default_factory=list)
    time_limit: float = 20.0
    signature: str = ""
    policy: Policy = field(default_factory=Policy)

    @property
    def forbidden_names(self) -> list[str]:
        """Every name the guard refuses during a graded call of this exercise."""
        names = self.policy.shortcuts
        return names + [s for s in self.shortcuts if s not in names]

    def forbidden(self) -> Forbidden:
        return resolve(self.forbidden_names, self.policy.allowed)

    def cases_group(self, group: str):
        """The generator of ``group`` (hidden groups loaded where they exist), or None."""
        if group not in self.groups:
            from .hidden import load_hidden
            load_hidden(self.id.split(".", 1)[0])
        return self.groups.get(group)

    def cases(self, group: str, seed: int | None) -> list[Case]:
        """The cases of ``group``, generated from ``seed`` (a fixed seed per group if None)."""
        if group not in self.groups:
            from .hidden import load_hidden, missing_group_message
            load_hidden(self.id.split(".", 1)[0])
            if group not in self.groups:
                raise ValueError(missing_group_message(self, group))
        rng = np.random.default_rng(seed if seed is not None else _stable_seed(self.id + group))
        return self.groups[group](rng)


def _stable_seed(text: str) -> int:
    return sum((i + 1) * ord(c) for i, c in enumerate(text)) % (2**31)


_REGISTRY: dict[str, Exercise] = {}


def register(exercise: Exercise) -> Exercise:
    """Add an exercise to the registry (modules ``odolib.grading.exercises.mNN`` call this on import)."""
    _REGISTRY[exercise.id] = exercise
    return exercise


def get_exercise(exercise_id: str) -> Exercise:
    """The registered exercise ``"mNN.function"``, importing ``odolib.grading.exercises.mNN`` on demand."""
    if exercise_id not in _REGISTRY:
        module = exercise_id.split(".", 1)[0]
        try:
            importlib.import_module(f"odolib.grading.exercises.{module}")
        except ModuleNotFoundError:
            pass
    try:
        return _REGISTRY[exercise_id]
    except KeyError:
        raise ValueError(f"exercise_id: unknown exercise {exercise_id!r}; known: "
                         f"{', '.join(sorted(_REGISTRY)) or 'none loaded'}") from None


def exercise_ids(module: str | None = None) -> list[str]:
    """Ids of the registered exercises (of one module, e.g. ``"m00"``, imported on demand)."""
    if module is not None:
        importlib.import_module(f"odolib.grading.exercises.{module}")
    return sorted(k for k in _REGISTRY if module is None or k.startswith(module + "."))


# --------------------------------------------------------------------------------------------
# Calling the student's function (in the student's kernel)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ErrorInfo:
    """An exception raised by the student's function, as plain data.

    type: the class name; bases: ``module.qualname`` of the class and of every base class;
    message: ``str(exception)`` (shortened); where: "line N of your cell, in f" (or "").
    """

    type: str
    bases: tuple[str, ...]
    message: str
    where: str = ""

    @classmethod
    def from_exception(cls, exc: BaseException, where: str = "", limit: int = 2000) -> "ErrorInfo":
        text = str(exc)
        if len(text) > limit:
            text = text[:limit] + " ..."
        bases = tuple(f"{k.__module__}.{k.__qualname__}" for k in type(exc).__mro__)
        return cls(type(exc).__name__, bases, text, where)

    def is_a(self, kind: type[BaseException]) -> bool:
        return f"{kind.__module__}.{kind.__qualname__}" in self.bases


@dataclass
class Outcome:
    """What one call of the student's function gave: its value, or the exception it raised, or
    that it used a shortcut, ran out of time, or modified its input in place. ``printed`` is
    what it wrote to stdout/stderr, ``warnings`` the warnings it raised; ``ran`` is False for a
    case the check did not get to (it stopped at an earlier timeout or shortcut)."""

    value: Any = None
    error: ErrorInfo | None = None
    shortcut: str | None = None
    timeout: bool = False
    mutated: str | None = None
    printed: str = ""
    warnings: tuple[str, ...] = ()
    ran: bool = True


def _student_location(exc: BaseException, fn: Callable) -> str:
    """Where in the student's cell the exception happened: "line N of your cell, in f"."""
    try:
        student_file = inspect.unwrap(fn).__code__.co_filename
    except AttributeError:
        student_file = None
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if f.filename == student_file or "ipykernel_" in f.filename
            or f.filename.startswith("<ipython-input")]
    if not mine:
        return ""
    last = mine[-1]
    inside = ""
    if frames and frames[-1] is not last:
        lib = frames[-1].filename
        for marker in ("site-packages/", "dist-packages/", "lib/python"):
            if marker in lib:
                lib = lib.split(marker, 1)[1]
                break
        inside = f", inside {lib.split('/')[0].replace('.py', '')}"
    return f"line {last.lineno} of your cell, in {last.name}{inside}"


def _mutated(args, kwargs, args_after, kwargs_after) -> str | None:
    for i, (a, b) in enumerate(zip(args, args_after)):
        if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape:
            if not np.array_equal(a, b, equal_nan=True):
                return f"argument {i + 1}"
    for k, v in kwargs.items():
        b = kwargs_after.get(k)
        if isinstance(v, np.ndarray) and isinstance(b, np.ndarray) and v.shape == b.shape:
            if not np.array_equal(v, b, equal_nan=True):
                return f"argument {k!r}"
    return None


class _Tee(io.StringIO):
    """Collects what the student's function prints, up to a limit."""

    LIMIT = 4000

    def write(self, text):
        if self.tell() < self.LIMIT:
            super().write(text[: self.LIMIT - self.tell()])
        return len(text)


def call_student(fn: Callable, args: tuple, kwargs: dict, budget: Budget, forbidden: Forbidden,
                 capture: bool = False) -> Outcome:
    """Call ``fn`` on deep copies of ``args``/``kwargs`` under the shortcut guard and within the
    time ``budget``; the outcome says what happened. With ``capture``, what the function prints
    and the warnings it raises are collected instead of shown (the grader's runner)."""
    call_args = copy.deepcopy(args)
    call_kwargs = copy.deepcopy(kwargs)
    out = Outcome()
    hook = None
    printed = _Tee()
    caught: list = []
    try:
        inner = inspect.unwrap(fn)
        namespaces = [getattr(inner, "__globals__", {}), *(getattr(inner, "__closure__", None) or ())]
        with contextlib.ExitStack() as stack:
            if capture:
                stack.enter_context(contextlib.redirect_stdout(printed))
                stack.enter_context(contextlib.redirect_stderr(printed))
                caught = stack.enter_context(warnings.catch_warnings(record=True))
                warnings.simplefilter("always")
            stack.enter_context(budget.run())
            hook = stack.enter_context(guard(forbidden, namespaces))
            out.value = fn(*call_args, **call_kwargs)
    except CheckTimeout:
        out.timeout = True
    except ShortcutUsed as exc:
        out.shortcut = exc.name
    except Exception as exc:  # the student's error, reported in words
        out.error = ErrorInfo.from_exception(exc, _student_location(exc, fn))
    if hook is not None and hook.violation:
        out.shortcut = hook.violation
    out.mutated = _mutated(args, kwargs, call_args, call_kwargs)
    out.printed = printed.getvalue()
    out.warnings = tuple(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))[:5]
    return out


def run_local(ex: Exercise, fn: Callable, cases: list[Case], capture: bool = False) -> list[Outcome]:
    """Call ``fn`` on every case in this process (one time budget for all of them); after a
    timeout or a shortcut the remaining cases are not run (``Outcome.ran = False``)."""
    forbidden = ex.forbidden()
    budget = Budget(ex.time_limit)
    outcomes: list[Outcome] = []
    for case in cases:
        if outcomes and (outcomes[-1].timeout or outcomes[-1].shortcut or not outcomes[-1].ran):
            outcomes.append(Outcome(ran=False))
            continue
        outcomes.append(call_student(fn, case.args, case.kwargs, budget, forbidden, capture))
    return outcomes


# --------------------------------------------------------------------------------------------
# Judging an outcome (in the grader's process, or in the kernel for the visible tests)
# --------------------------------------------------------------------------------------------

def _short(value) -> str:
    """One-line rendering of an argument: small vectors and scalars in full, larger arrays by shape."""
    arr = value if isinstance(value, np.ndarray) else None
    if arr is None and isinstance(value, list) and value and not isinstance(value[0], str):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = None
    if arr is not None and (arr.ndim > 1 or arr.size > 6):
        return f"<{'x'.join(map(str, arr.shape))} array>"
    return describe(value, 120).replace("\n", " ")


def _format_call(name: str, case: Case) -> str:
    parts = [_short(a) for a in case.args]
    parts += [f"{k}={_short(v)}" for k, v in case.kwargs.items()]
    text = f"{name}({', '.join(parts)})"
    return text if len(text) < 300 else text[:295] + " ...)"


class CheckFailed(AssertionError):
    """The AssertionError of a failed check. In Jupyter it is shown as its message only (IPython's
    ``_render_traceback_`` protocol): the grader's own frames say nothing to a student."""

    def _render_traceback_(self) -> list[str]:
        return ["\x1b[0;31mCheck failed\x1b[0m: " + str(self).split("\n", 1)[0],
                *str(self).split("\n")[1:]]


def _diagnose(ex: Exercise, case: Case, got, expected) -> str | None:
    for m in ex.mistakes:
        try:
            if m.wrong is not None:
                wrong = m.wrong(*copy.deepcopy(case.args), **copy.deepcopy(case.kwargs))
                cmp = case.compare or ex.compare
                if cmp(got, wrong) is None:
                    return m.message
            elif m.detect is not None and m.detect(got, expected, case):
                return m.message
        except Exception:  # a mistake model that does not apply to this case
            continue
    return None


def judge(ex: Exercise, case: Case, out: Outcome, name: str) -> str | None:
    """None if the case passed, else the failure text for this case."""
    head = f"Case: {case.description}\n  call: {_format_call(name, case)}\n"
    if not out.ran:
        return f"{head}  problem: not run (the check stopped at an earlier case)"
    if out.shortcut:
        return (f"{head}  problem: your function called `{out.shortcut}`, which does this "
                f"exercise's job. Implement it yourself (you may use it afterwards to compare).")
    if out.timeout:
        return (f"{head}  problem: no result within the time limit of this check "
                f"({ex.time_limit:g} s in total): an endless loop, or far too slow?")
    if case.raises is not None:
        if out.error is None:
            return (f"{head}  problem: this input is invalid, so your function should raise "
                    f"{case.raises.__name__}, but it returned {describe(out.value, 160)}")
        if out.error.is_a(case.raises):
            return None
        return (f"{head}  problem: expected {case.raises.__name__} for this invalid input, but "
                f"your function raised {out.error.type}: {out.error.message}"
                + (f" ({out.error.where})" if out.error.where else ""))
    if out.error is not None:
        if out.error.is_a(NotImplementedError):
            return (f"{head}  problem: `{name}` is not implemented yet: replace the "
                    f"`raise NotImplementedError()` line with your code.")
        where = f" ({out.error.where})" if out.error.where else ""
        return f"{head}  problem: your function raised {out.error.type}: {out.error.message}{where}"
    if out.mutated:
        return (f"{head}  problem: your function modified its input ({out.mutated}) in place; "
                f"work on a copy so the caller's data stays intact")
    if case.verify is not None:
        problem = case.verify(out.value)
        expected = None
        shown = ""
    else:
        expected = case.expected if case.expected is not None else ex.reference(
            *copy.deepcopy(case.args), **copy.deepcopy(case.kwargs))
        problem = (case.compare or ex.compare)(out.value, expected)
        shown = f"  expected: {_indent(describe(expected))}\n"
    if problem is None:
        return None
    text = f"{head}{shown}  got:      {_indent(describe(out.value))}\n  problem:  {problem}"
    cause = case.hint or _diagnose(ex, case, out.value, expected)
    if cause:
        text += f"\n  probable cause: {cause}"
    return text


def _indent(text: str, n: int = 12) -> str:
    return text.replace("\n", "\n" + " " * n)


@dataclass
class CheckResult:
    """What a check found.

    passed, total: cases passed and run (or due); failures: the failure text of each failing
    case; weight_passed, weight_total: the cases' weights; shortcut: the forbidden name used, if
    any; notes: what the checks themselves printed (e.g. a drift against KISS-ICP's).
    ``fraction`` is the share of the points this result earns: weight_passed / weight_total,
    and 0 when a shortcut was used anywhere.
    """

    exercise: str
    group: str
    passed: int
    total: int
    failures: list[str]
    function: str = ""
    weight_passed: float = 0.0
    weight_total: float = 0.0
    shortcut: str | None = None
    stopped: bool = False
    notes: str = ""
    not_run: int = 0

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def fraction(self) -> float:
        if self.shortcut or self.weight_total <= 0:
            return 0.0 if (self.shortcut or self.failures) else 1.0
        return self.weight_passed / self.weight_total

    @property
    def message(self) -> str:
        if not self.failures:
            return f"✔ {self.function}: all {self.total} {self.group} case(s) passed."
        others = len(self.failures) - 1
        more = f"\n\n({others} more failing case{'s' if others > 1 else ''} not shown.)" if others else ""
        if self.stopped:
            more += "\n\n(The check stopped at this case" + (
                f"; {self.not_run} later case(s) were not run.)" if self.not_run else ".)")
        return (f"{self.function}: {len(self.failures)} of {self.total} {self.group} case(s) failed.\n\n"
                f"{self.failures[0]}{more}")

    def __repr__(self) -> str:
        return f"CheckResult({self.exercise} {self.group}: {self.passed} of {self.total} passed)"


def evaluate(ex: Exercise, name: str, cases: list[Case], outcomes: list[Outcome], label: str) -> CheckResult:
    """Judge every outcome against its case. Cases without an outcome, or not run because the
    check stopped at a timeout or a shortcut, count as failed in the score but are not listed;
    what the checks print is kept in ``notes``."""
    failures: list[str] = []
    weight_passed = weight_total = 0.0
    passed = run = 0
    shortcut = None
    stopped = False
    notes = io.StringIO()
    with contextlib.redirect_stdout(notes):
        for i, case in enumerate(cases):
            weight_total += case.weight
            out = outcomes[i] if i < len(outcomes) else Outcome(ran=False)
            if not out.ran:
                continue
            run += 1
            try:
                failure = judge(ex, case, out, name)
            except Exception as exc:  # a result the comparers cannot read at all
                failure = (f"Case: {case.description}\n  problem: your result could not be compared "
                           f"({type(exc).__name__}: {exc})")
            shortcut = shortcut or out.shortcut
            stopped = stopped or out.timeout or bool(out.shortcut)
            if failure is None:
                passed += 1
                weight_passed += case.weight
            else:
                failures.append(failure)
    not_run = len(cases) - run
    if not_run and not failures:
        failures.append(f"{not_run} case(s) were not run: your kernel returned no result for them.")
    return CheckResult(ex.id, label, passed, run, failures, name, weight_passed, weight_total,
                       shortcut, stopped, notes.getvalue(), not_run)


def check(exercise_id: str, fn: Callable, cases: str | Iterable[str] = "basic",
          seed: int | None = None, quiet: bool = False) -> CheckResult:
    """Check the student's ``fn`` on the case group(s) ``cases`` of exercise ``exercise_id``.

    exercise_id: e.g. ``"m00.se2"``. fn: the student's function. cases: ``"basic"`` (visible
    tests), ``"hidden"`` (hidden tests: only where the instructor's hidden cases are present) or
    another group of the exercise, or several. seed: seed of the randomly generated cases.

    Raises AssertionError with a readable explanation when any case fails; prints a one-line
    summary when all pass (unless ``quiet``) and returns a CheckResult.
    """
    __tracebackhide__ = True  # pytest hides this frame in its tracebacks
    ex = get_exercise(exercise_id)
    name = getattr(fn, "__name__", ex.function)
    if not callable(fn):
        raise CheckFailed(f"{ex.function}: expected your function, got {describe(fn)}; "
                          f"did you run the cell that defines `{ex.function}`?")
    groups = [cases] if isinstance(cases, str) else list(cases)
    all_cases = [case for group in groups for case in ex.cases(group, seed)]
    outcomes = run_local(ex, fn, all_cases)
    result = evaluate(ex, name, all_cases, outcomes, "+".join(groups))
    if result.notes and not quiet:
        print(result.notes, end="")
    if result.failures:
        raise CheckFailed(result.message) from None
    if not quiet:
        print(result.message)
    return result
