"""Checking a student's function against the reference implementation.

An :class:`Exercise` is registered under an id such as ``"m02.umeyama"``. It knows

* its **reference** implementation (in ``odolib``),
* **case groups**: functions of a random generator that return the cases of a group. The
  ``"basic"`` cases are public (the visible test cells run them); the hidden groups are not part
  of the installed package: they live with the instructor (``course/hidden/``, loaded by
  :mod:`odolib.grading.hidden` where that folder exists),
* how to **compare** a result with the expected one (tolerances, angles modulo 2π, ...),
* the **known mistakes** of the exercise (a wrong implementation or a predicate, and the sentence
  that explains it), used to say what is probably wrong; after them, generic detectors say what
  a wrong result shows (the expected one transposed, in degrees, right up to row k, ...: see
  :func:`_generic_cause`),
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
import functools
import importlib
import inspect
import io
import itertools
import re
import time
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
    argument: for a case with ``raises``, the name of the argument the exception's message must
        name (the course's convention: a ValueError says which argument is wrong); None: any message.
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
    argument: str | None = None


@dataclass
class Mistake:
    """A known mistake: ``wrong`` computes what the mistaken function returns for the case's
    arguments, or ``detect(got, expected, case)`` recognises it; ``message`` explains it. A
    ``detect`` may return a string instead of True: the message then, with the case's numbers in it."""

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
    """The probable cause of a failing result: ``None`` returned, else the first of the
    exercise's known mistakes that matches, else what the result itself shows
    (:func:`_generic_cause`); None if nothing fits."""
    if got is None:
        return NONE_RETURNED
    for m in ex.mistakes:
        try:
            if m.wrong is not None:
                wrong = m.wrong(*copy.deepcopy(case.args), **copy.deepcopy(case.kwargs))
                cmp = case.compare or ex.compare
                if cmp(got, wrong) is None:
                    return m.message
            elif m.detect is not None:
                found = m.detect(got, expected, case)
                if found:
                    return found if isinstance(found, str) else m.message
        except Exception:  # a mistake model that does not apply to this case
            continue
    try:
        return _generic_cause(ex, case, got, expected)
    except Exception:  # a result too odd to explain
        return None


# --------------------------------------------------------------------------------------------
# Generic diagnoses: what a wrong result shows (after the exercise's own mistakes)
# --------------------------------------------------------------------------------------------
#
# Every detector is exact. Either it names a change of the student's result -- transposed,
# negated, in degrees, two columns swapped, shifted by one row -- and fires only if the case
# itself accepts the changed result (the exercise's comparer against the expected value, or the
# case's ``verify``), so the message "your result is the expected one transposed" is true within
# the check's own tolerance; or it states a fact about the result (it is the identity, equals
# an argument, is right up to row k, is wrong only in column 2), found with the same comparer.
# The messages say what the result shows, and ask about the likely slip. They run on failing
# results only, never on a correct one.

#: The cause given when the function returned None.
NONE_RETURNED = "your function returns None: is the `return` statement missing (or does it print instead)?"

_DEGREES = 180.0 / np.pi
#: Factors a result may be off by, with what they say.
_NAMED_FACTORS = (
    (_DEGREES, "is in degrees where radians are expected (180/π times the expected value): a np.degrees "
               "too many, or a np.radians missing?"),
    (1.0 / _DEGREES, "is π/180 times the expected value: a np.radians too many (the value already is "
                     "in radians)?"),
    (2.0, "is twice the expected value: a factor 2 too many (or a ½ missing)?"),
    (0.5, "is half the expected value: a factor ½ too many (or a 2 missing)?"),
    (4.0, "is four times the expected value: a factor (2²) too many?"),
    (0.25, "is a quarter of the expected value: a factor ¼ too many (or a 2² missing)?"),
)
#: Argument names of angles (the degrees / radians variants of :func:`_changed_inputs`).
_ANGLE_NAMES = re.compile(r"theta|yaw|pitch|roll|lat|lon|angle|heading|phi|psi|bearing", re.IGNORECASE)
#: Seconds the detectors that rerun the reference (:func:`_changed_inputs`) may take per case.
_RERUN_SECONDS = 0.5


@dataclass
class _Target:
    """One array of a wrong result to explain.

    value: the student's array (None for a None); expected: the expected array (None for a case
    with ``verify``); accepts(candidate): would the case pass with ``candidate`` in the place of
    this array; label: how a message names it ("your result", "the 2nd value your function
    returns (t)"), short: in a list ("t", "the 2nd value"); arguments: the case's numeric
    arguments by name.
    """

    value: np.ndarray | None
    expected: np.ndarray | None
    accepts: Callable[[np.ndarray], bool]
    label: str
    arguments: list[tuple[str, np.ndarray]] = field(default_factory=list)
    short: str = "your result"


def _as_array(value) -> np.ndarray | None:
    """``value`` as a float array, or None if it is not numbers."""
    if value is None or isinstance(value, (dict, str, bytes)):
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr


def _like(original, candidate: np.ndarray):
    """``candidate`` in the form of the student's ``original`` (tuple, list, number, integer array)."""
    if isinstance(original, (tuple, list)) and candidate.ndim == 1:
        values = [float(v) for v in candidate]
        return tuple(values) if isinstance(original, tuple) else values
    if np.isscalar(original) and candidate.size == 1:
        return float(candidate.reshape(()))
    kind = np.asarray(original).dtype.kind
    if kind in "iub" and np.all(candidate == np.round(candidate)):
        return candidate.astype(np.asarray(original).dtype)
    return candidate


def _argument_names(ex: Exercise, n: int) -> list[str]:
    """The names of the first ``n`` positional arguments, from the exercise's signature."""
    text = ex.signature.split("->", 1)[0]
    inner = text[text.find("(") + 1: text.rfind(")")] if "(" in text else ""
    names, depth, current = [], 0, ""
    for ch in inner + ",":
        depth += ch in "([{"
        depth -= ch in ")]}"
        if ch == "," and depth == 0:
            names.append(current.split("=")[0].strip())
            current = ""
        else:
            current += ch
    return [names[i] if i < len(names) and names[i].isidentifier() else f"argument {i + 1}" for i in range(n)]


def _numeric_arguments(ex: Exercise, case: Case) -> list[tuple[str | int, str, np.ndarray]]:
    """(position or keyword, name, float array) of the case's float-valued arguments."""
    out = []
    slots = list(zip(range(len(case.args)), _argument_names(ex, len(case.args)), case.args))
    slots += [(k, k, v) for k, v in case.kwargs.items()]
    for key, name, value in slots:
        try:
            if np.asarray(value).dtype.kind != "f":   # numbers, not flags, counts or indices
                continue
        except (TypeError, ValueError):
            continue
        arr = _as_array(value)
        if arr is not None and arr.size and np.all(np.isfinite(arr)):
            out.append((key, name, arr))
    return out


def _ordinal(k: int) -> str:
    return ("1st", "2nd", "3rd")[k] if k < 3 else f"{k + 1}th"


def _targets(ex: Exercise, case: Case, got, expected) -> tuple[list[_Target], list[str]]:
    """The arrays of the result to explain -- the result itself, or each wrong part of a tuple --
    and the short names of the parts that are right."""
    cmp = case.compare or ex.compare

    def passes(candidate) -> bool:
        try:
            with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                return (case.verify(candidate) if case.verify is not None else cmp(candidate, expected)) is None
        except Exception:  # a candidate the comparer cannot read: not accepted
            return False

    def plain(accepts, exp):
        """``accepts``, and for a comparer that works modulo 2π (angles) only candidates near the
        expected value itself: 4·(π/2) is not "four times" 0."""
        if exp is None or exp.size == 0 or not accepts(exp + 2 * np.pi):
            return accepts
        return lambda c: c.shape == exp.shape and bool(np.all(np.abs(c - exp) < 0.1)) and accepts(c)

    arguments = [(name, arr) for _, name, arr in _numeric_arguments(ex, case)]
    reference = got if expected is None else expected
    is_parts = isinstance(reference, (tuple, list)) and not all(np.isscalar(v) for v in reference)
    if not is_parts:
        arr, exp = _as_array(got), _as_array(expected)
        return ([] if arr is None else [_Target(arr, exp, plain(lambda c: passes(_like(got, c)), exp),
                                                "your result", arguments)]), []
    if not isinstance(got, (tuple, list)) or len(got) != len(reference):
        return [], []
    targets, right = [], []
    for k, part in enumerate(got):
        def accepts(c, k=k, part=part):
            parts = list(reference)
            parts[k] = _like(part, c)
            return passes(tuple(parts) if isinstance(got, tuple) else parts)

        value = _as_array(part)
        if value is None and part is not None:
            continue
        name, short = "", f"the {_ordinal(k)} value"
        if expected is not None:
            parts = list(expected)
            parts[k] = part
            problem = cmp(tuple(parts) if isinstance(got, tuple) else parts, expected)
            is_right = problem is None
            if is_right:    # its name, from the comparer's message for a NaN in its place
                probe = _as_array(expected[k])
                parts[k] = None if probe is None else np.full(probe.shape, np.nan)
                problem = cmp(tuple(parts) if isinstance(got, tuple) else parts, expected)
            found = re.match(r"([A-Za-z_]\w{0,15}): ", problem or "")
            name, short = (f" ({found.group(1)})", found.group(1)) if found else (name, short)
            if is_right:
                right.append(short)
                continue
        exp = _as_array(expected[k]) if expected is not None else None
        targets.append(_Target(value, exp, plain(accepts, exp),
                               f"the {_ordinal(k)} value your function returns{name}", arguments, short))
    return targets, right


def _generic_cause(ex: Exercise, case: Case, got, expected) -> str | None:
    """What a failing result shows, in words, or None: the result's values in another order
    (a tuple), then for each array to explain (:func:`_targets`) the exact detectors
    (:data:`_EXACT`), then the reference rerun on changed inputs (:func:`_changed_inputs`), then
    the detectors of partly right results (:data:`_PARTIAL`), and last, for a tuple, which of
    its values are wrong and which right."""
    if case.verify is None and expected is None:
        return None
    order = _tuple_order(ex, case, got, expected)
    if order:
        return order
    targets, right = _targets(ex, case, got, expected)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        for tier in (_EXACT, None, _PARTIAL):
            calls = [lambda: _changed_inputs(ex, case, got, expected)] if tier is None else \
                [functools.partial(detect, target) for target in targets for detect in tier]
            for call in calls:
                try:
                    cause = call()
                except Exception:  # noqa: BLE001 - a detector that cannot read this result
                    cause = None
                if cause:
                    return cause
    if right and targets:
        wrong = [t.short for t in targets]
        return (f"{_and(wrong)} {'is' if len(wrong) == 1 else 'are'} wrong, but {_and(right)} "
                f"{'is' if len(right) == 1 else 'are'} right: look at the step that computes "
                f"{'it' if len(wrong) == 1 else 'them'}")
    return None


def _and(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _tuple_order(ex: Exercise, case: Case, got, expected) -> str | None:
    """A tuple result whose values are the expected ones in another order."""
    if not (isinstance(got, (tuple, list)) and isinstance(expected, (tuple, list))) or not 2 <= len(got) <= 4 \
            or len(got) != len(expected):
        return None
    cmp = case.compare or ex.compare
    for order in itertools.permutations(range(len(got))):
        if list(order) == sorted(order):
            continue
        try:
            if cmp(type(got)(got[i] for i in order), expected) is None:
                shown = ", ".join(f"the {_ordinal(i)}" for i in order)
                return (f"your function returns the expected values in another order: the expected tuple is "
                        f"({shown}) of yours")
        except Exception:  # noqa: BLE001
            continue
    return None


def _is_matrix(a: np.ndarray) -> bool:
    return a.ndim >= 2 and a.shape[-1] == a.shape[-2] >= 2


def _is_transform(e: np.ndarray | None) -> bool:
    """A homogeneous transform [[R, t], [0, 1]] with a translation (a rotation about z, whose last
    row is [0, 0, 1] too, is not one)."""
    return (e is not None and e.ndim == 2 and _is_matrix(e) and _close(e[-1], np.eye(len(e))[-1])
            and bool(np.any(np.abs(e[:-1, -1]) > 1e-12)))


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-9, atol=1e-12))


def _fmt(values: np.ndarray) -> str:
    values = np.asarray(values, dtype=float)
    return f"{values.ravel()[0]:.4g}" if values.size == 1 else np.array2string(values, precision=4, suppress_small=True)


def _d_none(t: _Target) -> str | None:
    return f"{t.label} is None: is a value missing from your `return`?" if t.value is None else None


def _d_nonfinite(t: _Target) -> str | None:
    """NaN or infinite values (where the expected ones are finite)."""
    a, e = t.value, t.expected
    if a is None or np.all(np.isfinite(a)) or (e is not None and (e.shape != a.shape or not np.all(np.isfinite(e)))):
        return None
    bad = ~np.isfinite(a)
    if e is not None and t.accepts(np.where(bad, e, a)):
        return (f"{t.label} is right except in {_where(bad)}, which {'is' if bad.sum() == 1 else 'are'} NaN or "
                f"infinite: a division by zero (0/0) for that input?")
    return (f"{t.label} has NaN or infinite values in {_where(bad)}: a division by zero, or the square root or "
            f"log of a negative number?")


def _d_homogeneous(t: _Target) -> str | None:
    """A homogeneous transform whose last row is not [0, ..., 0, 1]."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or not _is_matrix(a) or a.ndim != 2:
        return None
    if _is_transform(e) and not np.allclose(a[-1], np.eye(a.shape[0])[-1], rtol=0, atol=1e-9):
        return (f"the last row of {t.label} is not [0, ..., 0, 1] (the expected one's is): is something written "
                f"into the last row that belongs into the last column (T[n-1, :n-1] for T[:n-1, n-1]), or is the "
                f"matrix transposed?")
    return None


def _d_shape(t: _Target) -> str | None:
    """Right values in another shape, a row missing, or a row too many."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape == e.shape:
        return None
    if a.size == 0 and e.size > 0:
        return (f"{t.label} is empty (shape {a.shape}), the expected one has {len(e)} rows: does a filter or a "
                f"test drop everything (a comparison the wrong way round, a distance with the wrong sign)?")
    if a.ndim == 0 and e.ndim >= 1 and e.size > 1:
        if t.accepts(np.full(e.shape, float(a))):
            return (f"{t.label} is a single number where an array of shape {e.shape} is expected (the number is "
                    f"right for every entry): return an array of that shape")
        return (f"{t.label} is a single number where an array of shape {e.shape} is expected: a constant returned "
                f"where an elementwise expression belongs?")
    shapes = f"(shape {a.shape} instead of {e.shape})"
    if a.size == e.size and e.size > 1:
        if a.ndim == 2 and a.T.shape == e.shape and t.accepts(a.T):
            return f"{t.label} is the expected one transposed {shapes}: points are rows"
        if t.accepts(a.reshape(e.shape)):
            return f"{t.label} has the expected values, but in another shape {shapes}"
    if a.ndim == e.ndim == 2 and a.shape[0] == e.shape[0] and abs(a.shape[1] - e.shape[1]) == 1:
        for j in range(max(a.shape[1], e.shape[1])):
            if a.shape[1] < e.shape[1] and t.accepts(np.insert(a, j, e[:, j], axis=1)):
                return (f"{t.label} lacks column {j} of the expected one {shapes}: a loop or a slice that "
                        f"leaves out a coordinate (range(1, n), [:, :k])?")
            if a.shape[1] > e.shape[1] and t.accepts(np.delete(a, j, axis=1)):
                return (f"{t.label} has one column too many {shapes}: without its column {j} it is the "
                        f"expected one (a homogeneous coordinate kept, or a column stacked twice?)")
    if a.ndim == e.ndim >= 1 and a.shape[1:] == e.shape[1:] and len(e) >= 2:
        if len(a) == len(e) - 1 and t.accepts(np.concatenate([e[:1], a])):
            return (f"{t.label} is the expected one without its first row ({len(a)} rows instead of "
                    f"{len(e)}): is the initial value (row 0) missing?")
        if len(a) == len(e) - 1 and t.accepts(np.concatenate([a, e[-1:]])):
            return (f"{t.label} is the expected one without its last row ({len(a)} rows instead of "
                    f"{len(e)}): does a loop or a slice stop one step early?")
        if len(a) == len(e) + 1 and t.accepts(a[1:]):
            return f"{t.label} is the expected one with an extra first row ({len(a)} rows instead of {len(e)})"
        if len(a) == len(e) + 1 and t.accepts(a[:-1]):
            return (f"{t.label} is the expected one with an extra last row ({len(a)} rows instead of "
                    f"{len(e)}): does a loop run one step too far?")
    return None


def _d_special(t: _Target) -> str | None:
    """The identity, all zeros or all ones, where the expected value is not."""
    a, e = t.value, t.expected
    if a is None or a.size == 0 or not np.all(np.isfinite(a)):
        return None
    if e is not None and a.shape != e.shape:
        return None
    if _is_matrix(a) and np.allclose(a, np.eye(a.shape[-1]), rtol=0, atol=1e-12) and not (
            e is not None and np.allclose(e, np.eye(a.shape[-1]), rtol=0, atol=1e-9)):
        which = "is the identity matrix" if a.ndim == 2 else "is a stack of identity matrices"
        return (f"{t.label} {which}, and the expected one is not: a matrix left at np.eye, or the "
                f"step that builds it skipped?")
    for value, words in ((0.0, "all zeros"), (1.0, "all ones")):
        if a.size > 1 and np.all(a == value) and not (e is not None and np.allclose(e, value, rtol=0, atol=1e-12)):
            return (f"{t.label} is {words}: is the step that computes it missing, or is the result "
                    f"never stored?")
    return None


def _d_argument(t: _Target) -> str | None:
    """An argument returned unchanged."""
    a = t.value
    if a is None or not (a.size > 1 or a.ndim >= 2):
        return None
    names = [f"`{name}`" for name, arg in t.arguments if _close(a, arg) and not np.all(arg == 0)]
    if not names:
        return None
    which = f"the argument {names[0]}" if len(names) == 1 else f"an argument ({_and(names)}, equal here)"
    return (f"{t.label} equals {which} unchanged: is the computation missing, or the input returned in "
            f"place of the result?")


def _d_transformed(t: _Target) -> str | None:
    """The expected value transposed, negated, inverted, scaled by a named factor, squared or
    square-rooted."""
    a = t.value
    if a is None or a.size == 0 or not np.all(np.isfinite(a)) or not np.any(a):
        return None
    stack = "every matrix of " if a.ndim > 2 else ""
    changes = []
    if _is_matrix(a) and not _close(a, np.swapaxes(a, -1, -2)):
        changes.append((np.swapaxes(a, -1, -2), f"{stack}{t.label} is the expected one transposed (rows and "
                                                f"columns exchanged): check the order of the indices, or a .T"))
    changes.append((-a, f"{t.label} is the negative of the expected one: a sign flipped (or a difference "
                        f"taken the other way round)?"))
    if _is_matrix(a) and np.all(np.linalg.cond(a) < 1e12):
        changes.append((np.linalg.inv(a), f"{stack}{t.label} is the inverse of the expected one: the "
                                          f"transform the other way round (T_b_a for T_a_b)?"))
    if a.ndim == 1 and 2 <= a.size <= 4 and abs(np.linalg.norm(a) - 1) > 1e-9:
        changes.append((a / np.linalg.norm(a), f"{t.label} points the right way but has length "
                                               f"{np.linalg.norm(a):.6g}, not 1: normalise it (divide by its norm)"))
    if a.ndim == 2 and 2 <= a.shape[1] <= 4 and np.all(np.linalg.norm(a, axis=1) > 0):
        changes.append((a / np.linalg.norm(a, axis=1, keepdims=True),
                        f"the rows of {t.label} point the right way but do not have length 1: normalise each row"))
    if t.expected is None:     # a case with several right answers: only the changes above are telling
        changes = [c for c in changes if t.accepts(c[0])]
        return changes[0][1] if changes else None
    changes += [(a / c, f"{t.label} {words}") for c, words in _NAMED_FACTORS]
    if a.size > 1 and np.all(a >= 0):
        changes.append((np.sqrt(a), f"{t.label} is the square of the expected one: a square too many "
                                    f"(e.g. a squared distance), or a np.sqrt missing?"))
    if a.size > 1:
        changes.append((a * np.abs(a), f"{t.label} is the square root of the expected one: a square missing?"))
    for candidate, message in changes:
        if t.accepts(candidate):
            return message
    return None


def _d_turns(t: _Target, half: bool = False) -> str | None:
    """Angles off by whole turns (2π) in some entries, or (``half``) by half turns (π)."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or not np.all(np.isfinite(a)):
        return None
    for period, words in ((2 * np.pi, "whole turns (multiples of 2π)"), (np.pi, "half turns (multiples of π)")):
        if period == np.pi and not half:
            continue
        k = np.round((a - e) / period)
        if period == np.pi and np.any((k != 0) & np.isclose(a, -e, rtol=1e-9, atol=1e-12)):
            continue          # an angle with a flipped sign (π/2 for −π/2): _d_signs says so
        if np.any(k != 0) and t.accepts(a - k * period):
            n = int(np.count_nonzero(k))
            where = f"in {n} of its {a.size} entries" if a.size > 1 else ""
            if period == np.pi:
                return (f"{t.label} differs from the expected one by {words} {where}: atan where atan2 "
                        f"belongs (the quadrant lost), or a direction reversed?")
            return (f"{t.label} differs from the expected one by {words} {where}: an angle wrapped "
                    f"where it should keep counting, or not wrapped where it should be?")
    return None


def _d_permuted(t: _Target) -> str | None:
    """The expected entries, columns or rows in another order (up to 4 of them)."""
    a = t.value
    if a is None or t.expected is None or a.ndim == 0 or not np.all(np.isfinite(a)):
        return None
    axes = []
    if a.ndim == 1 and 2 <= a.size <= 4:
        axes.append((0, "entries"))
    if a.ndim == 2 and 2 <= a.shape[1] <= 4:
        axes.append((1, "columns"))
    if a.ndim == 2 and 2 <= a.shape[0] <= 4:
        axes.append((0, "rows"))
    for axis, words in axes:
        n = a.shape[axis]
        for order in itertools.permutations(range(n)):
            if list(order) == list(range(n)):
                continue
            candidate = np.take(a, order, axis=axis)
            if _close(candidate, a) or not t.accepts(candidate):
                continue
            moved = [i for i in range(n) if order[i] != i]
            if len(moved) == 2:
                return f"{t.label} has {words} {moved[0]} and {moved[1]} swapped (the rest is right)"
            return (f"{t.label} has the expected {words} in another order: the expected {words} are yours "
                    f"in the order {list(order)}")
    return None


#: The detectors of :func:`_generic_cause` that explain a whole wrong array.
_EXACT = (_d_none, _d_nonfinite, _d_shape, _d_special, _d_transformed, _d_turns, _d_permuted, _d_homogeneous,
          _d_argument)


def _d_factor(t: _Target) -> str | None:
    """A constant multiple of the expected value (of varied values), or of some columns."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.size < 2 or not np.all(np.isfinite(a)):
        return None

    def factor(x, y):    # x = c y, for y with two different significant values
        big = np.abs(y) > max(1e-12, 1e-3 * np.abs(y).max())
        if len(np.unique(np.round(np.abs(y[big]) / np.abs(y).max(), 9))) < 2:
            return None
        c = float(np.dot(x.ravel(), y.ravel()) / np.dot(y.ravel(), y.ravel()))
        return c if np.isfinite(c) and abs(c) > 1e-12 and abs(c - 1) > 1e-6 else None

    c = factor(a, e)
    if c is not None and t.accepts(a / c):
        return (f"{t.label} is {c:.6g} times the expected one: a factor or a normalisation missing, "
                f"wrong or one too many?")
    if a.ndim == 2 and a.shape[0] >= 3 and 2 <= a.shape[1] <= 8:
        cs = np.ones(a.shape[1])
        for j in range(a.shape[1]):
            if not _close(a[:, j], e[:, j]):
                cj = factor(a[:, j], e[:, j])
                if cj is None:
                    return None
                cs[j] = cj
        if np.any(cs != 1) and t.accepts(a / cs):
            parts = [f"column {j} is {'the negative of' if abs(c + 1) < 1e-9 else f'{c:.6g} times'} the expected one"
                     for j, c in enumerate(cs) if c != 1]
            return f"in {t.label}, " + "; ".join(parts) + ": a sign or a factor wrong in what computes it?"
    return None


def _where(mask: np.ndarray, limit: int = 4) -> str:
    """Entries of a boolean mask in words: "entries [0, 1], [2, 2]" (the first few)."""
    idx = [list(map(int, i)) for i in np.argwhere(mask)]
    shown = ", ".join(str(i if len(i) > 1 else i[0]) for i in idx[:limit])
    more = f" and {len(idx) - limit} more" if len(idx) > limit else ""
    return f"entr{'y' if len(idx) == 1 else 'ies'} {shown}{more}"


def _d_signs(t: _Target) -> str | None:
    """The expected magnitudes with the sign flipped in some entries (not all: that is -expected)."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.size < 2 or not np.all(np.isfinite(a)):
        return None
    flipped = np.abs(a + e) < np.abs(a - e)
    if not flipped.any() or flipped.all() or not t.accepts(np.where(flipped, -a, a)):
        return None
    if a.ndim == 2 and a.shape[0] > 1:
        cols, rows = flipped.all(axis=0), flipped.all(axis=1)
        significant = flipped & (np.abs(e) > 1e-12)
        if np.array_equal(significant.any(axis=0), cols & significant.any(axis=0)) and cols.any():
            return (f"{t.label} has the expected values, but column(s) {', '.join(map(str, np.flatnonzero(cols)))} "
                    f"with the wrong sign: a sign flipped in what computes it?")
        if np.array_equal(significant.any(axis=1), rows & significant.any(axis=1)) and rows.any():
            return (f"{t.label} has the expected values, but row(s) {', '.join(map(str, np.flatnonzero(rows)))} "
                    f"with the wrong sign: a sign flipped in what computes it?")
    return (f"{t.label} has the expected magnitudes, but the wrong sign in {_where(flipped & (np.abs(e) > 1e-12))}: "
            f"a term with a flipped sign?")


def _d_offset(t: _Target) -> str | None:
    """The expected rows plus one and the same constant (an initial value or offset)."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.ndim == 0 or len(a) < 3 or not np.all(np.isfinite(a)):
        return None
    d = np.median(a - e, axis=0)
    if np.allclose(d, 0, rtol=0, atol=1e-12) or not t.accepts(a - d):
        return None
    if a.ndim == 1:
        return (f"{t.label} is off by the same {_fmt(d)} in every entry: an initial value or offset missing, "
                f"added twice, or with the wrong sign?")
    return (f"every row of {t.label} is off by the same {_fmt(d)}: an initial value or offset missing, added "
            f"twice, or with the wrong sign?")


def _d_shifted(t: _Target) -> str | None:
    """The expected rows shifted by one (row k holds the expected row k - 1, or k + 1)."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.ndim == 0 or len(a) < 4:
        return None
    if t.accepts(np.concatenate([e[1:], e[-1:]])):    # the expected rows shifted are still right
        return None
    if t.accepts(np.concatenate([a[1:], e[-1:]])):
        return (f"{t.label} lags the expected one by one step (its row k + 1 is the expected row k): an index "
                f"off by one, e.g. the value of step k stored at k + 1?")
    if t.accepts(np.concatenate([e[:1], a[:-1]])):
        return (f"{t.label} is one step ahead of the expected one (its row k is the expected row k + 1): an "
                f"index off by one, e.g. [k + 1] where [k] belongs?")
    return None


def _wrong_entries(t: _Target) -> np.ndarray | None:
    """The fewest entries that, set to the expected values, make the case pass (largest errors
    first), as a mask; None if even all differing entries do not (the comparer is not elementwise)."""
    a, e = t.value, t.expected
    diff = np.where(np.isfinite(a), np.abs(a - e), np.inf)
    score = (diff / (1e-9 + 1e-6 * np.abs(e))).ravel()
    order = np.argsort(-score, kind="stable")
    hi = int(np.count_nonzero(diff > 0))

    def fixed(m):
        flat = a.ravel().copy()
        flat[order[:m]] = e.ravel()[order[:m]]
        return t.accepts(flat.reshape(a.shape))

    if hi == 0 or not fixed(hi):
        return None
    lo = 0                       # fixed(lo) is False, fixed(hi) is True
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if fixed(mid) else (mid, hi)
    mask = np.zeros(a.size, dtype=bool)
    mask[order[:hi]] = True
    return mask.reshape(a.shape)


def _d_partly_right(t: _Target) -> str | None:
    """Right in a first part of the rows, or everywhere but some columns, rows or a few entries."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.size < 3:
        return None
    wrong = _wrong_entries(t)
    if wrong is None:
        return None
    rows = wrong.reshape(len(wrong), -1).any(axis=1) if a.ndim else np.array([True])
    k = int(np.argmax(rows))
    unit = "row" if a.ndim > 1 else "entry"
    if a.ndim >= 1 and len(a) >= 5 and k >= 1:
        first = f"{unit} 0" if k == 1 else f"{unit.replace('entry', 'entrie')}s 0 to {k - 1}"
        rest = a[k:]
        if np.all(rest == a[k - 1]):
            return (f"{t.label} is right in {first}, then stays at the value of {unit} {k - 1}: does a loop "
                    f"stop after its first pass, or is a step not carried forward?")
        if np.all(rest == 0):
            later = "rows" if unit == "row" else "entries"
            return (f"{t.label} is right in {first}, and 0 from {unit} {k} on: are the later {later} never "
                    f"computed (a loop that stops early)?")
        if len(rest) >= 2 and np.all(rest == rest[0]):
            return (f"{t.label} is right in {first}, then constant from {unit} {k} on: does a loop stop, or a "
                    f"step not carry the state forward?")
        if k >= 2 and rows[k:].all():
            return (f"{t.label} is right in {first} and wrong from {unit} {k} on: look at what your code does "
                    f"differently at that step")
    n_wrong = int(wrong.sum())
    homogeneous = _is_transform(e)      # its last row [0, ..., 0, 1] says nothing
    square = a.ndim == 2 and a.shape[0] == a.shape[1]
    few = n_wrong <= min(3, a.size // 3)
    if few and (square or a.ndim != 2):
        return (f"only {_where(wrong)} of {t.label} differ{'s' if n_wrong == 1 else ''} from the expected one "
                f"(the other {a.size - n_wrong} agree): look at the term that computes "
                f"{'it' if n_wrong == 1 else 'them'}")
    if a.ndim == 2 and a.shape[1] >= 2:
        for axis, words, fits in ((0, "column", a.shape[0] >= 3 or wrong.any(axis=0).sum() == 1),
                                  (1, "row", a.shape[0] <= 6)):
            bad = wrong.any(axis=axis)
            if not fits or bad.all() or (homogeneous and axis == 1 and bad[:-1].all()):
                continue
            which = ", ".join(map(str, np.flatnonzero(bad)))
            s = "s" if bad.sum() > 1 else ""
            return (f"only {words}{s} {which} of {t.label} differ{'' if s else 's'} from the expected one (the "
                    f"other {words}s agree): look at what computes {'them' if s else 'it'}")
    if a.size >= 10 and 2 * n_wrong <= a.size:
        return (f"only {n_wrong} of the {a.size} entries of {t.label} differ from the expected ones "
                f"({_where(wrong, 3)}): look at what those inputs have in common")
    return None


def _d_one_column(t: _Target) -> str | None:
    """One column of a tall array that is a multiple of the expected column, or off by a
    constant, while other columns differ too (often as a consequence: a heading off by a
    factor moves the positions)."""
    a, e = t.value, t.expected
    if a is None or e is None or a.shape != e.shape or a.ndim != 2 or a.shape[0] < 3 or not 2 <= a.shape[1] <= 8:
        return None
    for j in range(a.shape[1]):
        x, y = a[:, j], e[:, j]
        if _close(x, y):
            continue
        only = e.copy()
        big = np.abs(y) > max(1e-12, 1e-3 * np.abs(y).max())
        if np.count_nonzero(big) >= 2 and len(np.unique(np.round(np.abs(y[big]) / np.abs(y).max(), 9))) >= 2:
            c = float(x @ y / (y @ y))
            only[:, j] = x / c
            if abs(c - 1) > 1e-6 and t.accepts(only):
                what = "the negative of" if abs(c + 1) < 1e-9 else f"{c:.6g} times"
                return (f"column {j} of {t.label} is {what} the expected one, and the other columns differ too "
                        f"(perhaps as a consequence): a factor or a sign in what computes column {j}?")
        d = float(np.median(x - y))
        only[:, j] = x - d
        if abs(d) > 1e-12 and t.accepts(only):
            return (f"column {j} of {t.label} is off by the same {d:.6g} in every row, and the other columns differ "
                    f"too (perhaps as a consequence): an initial value or offset in column {j}?")
    return None


#: The detectors of :func:`_generic_cause` for results that are partly right.
_PARTIAL = (_d_factor, _d_signs, functools.partial(_d_turns, half=True), _d_offset, _d_shifted,
            _d_partly_right, _d_one_column)


def _changed_inputs(ex: Exercise, case: Case, got, expected) -> str | None:
    """The result equals the reference's for changed arguments: two of them swapped, one
    transposed, negated, 0, 1, an angle (by its name, :data:`_ANGLE_NAMES`) converted with
    np.radians or np.degrees, a flag flipped. Only where the expected value is the reference's
    and the changed result is not empty; within :data:`_RERUN_SECONDS`."""
    if case.verify is not None or case.expected is not None or expected is None:
        return None
    cmp = case.compare or ex.compare
    numeric = _numeric_arguments(ex, case)
    variants = []
    for (ka, na, a), (kb, nb, b) in itertools.combinations(numeric, 2):
        if a.shape == b.shape and not _close(a, b):
            variants.append(({ka: b, kb: a}, f"`{na}` and `{nb}` swapped: are they used the other way round?"))
    for key, name, a in numeric:
        if _is_matrix(a) and a.ndim == 2 and not _close(a, a.T):
            variants.append(({key: a.T}, f"`{name}` transposed: is `{name}` used transposed?"))
        if np.any(a):
            variants.append(({key: np.zeros_like(a)}, f"`{name}` = 0: is `{name}` left out?"))
            variants.append(({key: -a}, f"`{name}` negated: is its sign flipped where it is used?"))
        if a.size == 1 and a.ravel()[0] != 1:
            variants.append(({key: np.ones_like(a)}, f"`{name}` = 1: is `{name}` left out?"))
        if _ANGLE_NAMES.search(name):
            variants.append(({key: np.radians(a)}, f"np.radians({name}): is `{name}` converted to radians "
                                                    f"(it already is in radians)?"))
            variants.append(({key: np.degrees(a)}, f"np.degrees({name}): is `{name}` used as radians without "
                                                    f"np.radians (it is in degrees)?"))
    names = _argument_names(ex, len(case.args))
    flags = [(i, names[i], v) for i, v in enumerate(case.args) if isinstance(v, (bool, np.bool_))]
    flags += [(k, k, v) for k, v in case.kwargs.items() if isinstance(v, (bool, np.bool_))]
    for key, name, v in flags:
        variants.append(({key: not v}, f"{name}={not v}: is `{name}` ignored?"))
    start = time.perf_counter()
    for change, words in variants:
        if time.perf_counter() - start > _RERUN_SECONDS:
            break
        args = [change.get(i, v) for i, v in enumerate(case.args)]
        kwargs = {k: change.get(k, v) for k, v in case.kwargs.items()}
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                other = ex.reference(*args, **kwargs)
                if np.size(other) == 0 if not isinstance(other, (tuple, list)) else any(
                        np.size(v) == 0 for v in other if not isinstance(v, dict)):
                    continue          # an empty result says nothing
                if cmp(got, other) is None and cmp(other, expected) is not None:
                    return f"your result is the expected one for {words}"
        except Exception:  # noqa: BLE001 - an input the reference refuses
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
            if case.argument and not re.search(rf"(?<![\w.]){re.escape(case.argument)}(?!\w)", out.error.message):
                return (f"{head}  problem: right to raise {out.error.type} for this invalid input, but its message "
                        f"({out.error.message[:160]!r}) does not name the argument `{case.argument}`: say which "
                        f"argument is wrong and what was expected")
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
