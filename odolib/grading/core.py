"""Checking a student's function against the reference implementation.

An :class:`Exercise` is registered under an id such as ``"m02.umeyama"``. It knows

* its **reference** implementation (in ``odolib``),
* **case groups**: functions of a random generator that return the cases of a group; ``"basic"``
  cases are shown to students, ``"hidden"`` cases run in hidden test cells with a seed,
* how to **compare** a result with the expected one (tolerances, angles modulo 2π, ...),
* the **known mistakes** of the exercise (a wrong implementation or a predicate, and the sentence
  that explains it), used to say what is probably wrong,
* the **shortcuts** that may not be used (the reference itself, library functions for the job).

:func:`check` runs every case of a group, each under the shortcut guard and within the check's
time budget, and raises an ``AssertionError`` whose message describes the first failing case in
words, expected vs got, and the probable cause. Exceptions raised by the student's code are
reported with the line of the student's cell where they happened.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from .compare import compare_arrays, describe
from .guard import Forbidden, ShortcutUsed, guard, resolve
from .limits import Budget, CheckTimeout

__all__ = ["Case", "CheckFailed", "Mistake", "Exercise", "CheckResult", "register", "get_exercise", "check",
           "exercise_ids"]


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
    """

    description: str
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    expected: Any = None
    verify: Callable[[Any], str | None] | None = None
    raises: type[BaseException] | None = None
    compare: Callable[[Any, Any], str | None] | None = None
    hint: str | None = None


@dataclass
class Mistake:
    """A known mistake: ``wrong`` computes what the mistaken function returns for the case's
    arguments, or ``detect(got, expected, case)`` recognises it; ``message`` explains it."""

    message: str
    wrong: Callable[..., Any] | None = None
    detect: Callable[[Any, Any, Case], bool] | None = None


@dataclass
class Exercise:
    """A graded function and everything needed to check it (see the module docstring)."""

    id: str
    function: str
    reference: Callable[..., Any]
    groups: dict[str, Callable[[np.random.Generator], list[Case]]]
    compare: Callable[[Any, Any], str | None] = compare_arrays
    mistakes: list[Mistake] = field(default_factory=list)
    shortcuts: list[str] = field(default_factory=list)
    time_limit: float = 20.0
    signature: str = ""

    def cases(self, group: str, seed: int | None) -> list[Case]:
        if group not in self.groups:
            raise ValueError(f"cases: {self.id} has no case group {group!r}; "
                             f"use one of {sorted(self.groups)}")
        rng = np.random.default_rng(seed if seed is not None else _stable_seed(self.id + group))
        return self.groups[group](rng)


def _stable_seed(text: str) -> int:
    return sum((i + 1) * ord(c) for i, c in enumerate(text)) % (2**31)


_REGISTRY: dict[str, Exercise] = {}


def register(exercise: Exercise) -> Exercise:
    """Add an exercise to the registry (modules ``odolib.grading.mNN`` call this on import)."""
    _REGISTRY[exercise.id] = exercise
    return exercise


def get_exercise(exercise_id: str) -> Exercise:
    """The registered exercise ``"mNN.function"``, importing ``odolib.grading.mNN`` on demand."""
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
# Running the student's function
# --------------------------------------------------------------------------------------------

@dataclass
class _Outcome:
    value: Any = None
    error: BaseException | None = None
    error_where: str = ""
    shortcut: str | None = None
    timeout: bool = False
    args_after: Any = None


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


def _call(fn: Callable, case: Case, budget: Budget, forbidden: Forbidden) -> _Outcome:
    args = copy.deepcopy(case.args)
    kwargs = copy.deepcopy(case.kwargs)
    out = _Outcome()
    hook = None
    try:
        inner = inspect.unwrap(fn)
        namespaces = [getattr(inner, "__globals__", {}), *(getattr(inner, "__closure__", None) or ())]
        with budget.run(), guard(forbidden, namespaces) as hook:
            out.value = fn(*args, **kwargs)
    except CheckTimeout:
        out.timeout = True
    except ShortcutUsed as exc:
        out.shortcut = exc.name
    except Exception as exc:  # the student's error, reported in words
        out.error = exc
        out.error_where = _student_location(exc, fn)
    if hook is not None and hook.violation:
        out.shortcut = hook.violation
    out.args_after = (args, kwargs)
    return out


def _mutated(case: Case, after) -> str | None:
    args, kwargs = after
    for i, (a, b) in enumerate(zip(case.args, args)):
        if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape:
            if not np.array_equal(a, b, equal_nan=True):
                return f"argument {i + 1}"
    for k, v in case.kwargs.items():
        b = kwargs.get(k)
        if isinstance(v, np.ndarray) and isinstance(b, np.ndarray) and v.shape == b.shape:
            if not np.array_equal(v, b, equal_nan=True):
                return f"argument {k!r}"
    return None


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


@dataclass
class CheckResult:
    """What :func:`check` found: counts and the failure messages (empty when all passed)."""

    exercise: str
    group: str
    passed: int
    total: int
    failures: list[str]

    @property
    def ok(self) -> bool:
        return not self.failures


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


def _judge(ex: Exercise, case: Case, out: _Outcome, name: str) -> str | None:
    """None if the case passed, else the failure text for this case."""
    head = f"Case: {case.description}\n  call: {_format_call(name, case)}\n"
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
        if isinstance(out.error, case.raises):
            return None
        return (f"{head}  problem: expected {case.raises.__name__} for this invalid input, but "
                f"your function raised {type(out.error).__name__}: {out.error}"
                + (f" ({out.error_where})" if out.error_where else ""))
    if out.error is not None:
        if isinstance(out.error, NotImplementedError):
            return (f"{head}  problem: `{name}` is not implemented yet: replace the "
                    f"`raise NotImplementedError()` line with your code.")
        where = f" ({out.error_where})" if out.error_where else ""
        return f"{head}  problem: your function raised {type(out.error).__name__}: {out.error}{where}"
    mutated = _mutated(case, out.args_after)
    if mutated:
        return (f"{head}  problem: your function modified its input ({mutated}) in place; "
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


def check(exercise_id: str, fn: Callable, cases: str | Iterable[str] = "basic",
          seed: int | None = None, quiet: bool = False) -> CheckResult:
    """Check the student's ``fn`` on the case group(s) ``cases`` of exercise ``exercise_id``.

    exercise_id: e.g. ``"m00.se2"``. fn: the student's function. cases: ``"basic"`` (visible
    tests), ``"hidden"`` (hidden tests) or another group of the exercise, or several.
    seed: seed of the randomly generated cases (hidden tests use a fixed one).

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
    forbidden = resolve(ex.shortcuts)
    budget = Budget(ex.time_limit)
    failures: list[str] = []
    total = 0
    stopped = False
    for group in groups:
        if stopped:
            break
        for case in ex.cases(group, seed):
            total += 1
            out = _call(fn, case, budget, forbidden)
            failure = _judge(ex, case, out, name)
            if failure:
                failures.append(failure)
            if out.timeout or out.shortcut:
                stopped = True
                break  # no point in running the other cases
    label = "+".join(groups)
    result = CheckResult(ex.id, label, total - len(failures), total, failures)
    if failures:
        others = len(failures) - 1
        more = f"\n\n({others} more failing case{'s' if others > 1 else ''} not shown.)" if others else ""
        if stopped:
            more += "\n\n(The check stopped at this case.)"
        raise CheckFailed(f"{ex.function}: {len(failures)} of {total} {label} case(s) failed.\n\n"
                             f"{failures[0]}{more}") from None
    if not quiet:
        print(f"✔ {ex.function}: all {total} {label} case(s) passed.")
    return result
