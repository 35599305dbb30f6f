"""The shortcut policy by module and by job: for every exercise, a cheat calls each function its
policy refuses -- every public function, method and compiled class of each refused module
(``odolib`` or its reference modules, evo, pymap3d, filterpy, ahrs, kiss_icp, the job's parts of
scipy and OpenCV, ...) -- and the check stops it with the shortcut message, so the cheat's test
cell earns nothing. The refused call never runs: the guard raises at the call itself."""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import types

import pytest

from odolib.grading import exercise_ids, get_exercise, guard
from odolib.grading.core import evaluate, run_local
from odolib.grading.guard import _import_longest, _is_module_name

from .conftest import MODULES, REPO

PREFIXES = sorted({m.split("_", 1)[0] for m in MODULES})
SKIP = ("tests", "test", "testing", "conftest", "setup", "__main__", "benchmarks", "grading", "autograde")


def _modules(name: str):
    try:
        root = importlib.import_module(name)
    except BaseException:  # noqa: BLE001 - a package that cannot even be imported is not callable
        return []
    out = [root]
    for info in pkgutil.walk_packages(getattr(root, "__path__", []), name + "."):
        if any(part in SKIP for part in info.name.split(".")[1:]):
            continue
        try:
            out.append(importlib.import_module(info.name))
        except BaseException:  # noqa: BLE001 - (evo's command-line modules exit when imported wrongly)
            continue
    return out


def _callables(name: str) -> dict:
    """The public functions and classes of a refused module (or the refused callable itself)."""
    if not _is_module_name(name):
        obj, found = _import_longest(name)
        return {name: obj} if found and callable(obj) else {}
    found = {}
    for module in _modules(name):
        for attr, obj in vars(module).items():
            owner = getattr(obj, "__module__", "") or ""
            if attr.startswith("_") or not (owner == name or owner.startswith(name + ".")):
                continue
            if isinstance(obj, (types.FunctionType, types.BuiltinFunctionType, type)) or "cython" in type(obj).__name__:
                found[f"{owner}.{getattr(obj, '__qualname__', attr)}"] = obj
    return found


def _arguments(target) -> tuple[list, dict]:
    """None for every required argument (the call is refused before the body runs)."""
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return [], {}
    required = [p for p in sig.parameters.values() if p.default is p.empty
                and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    return ([None for p in required if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)],
            {p.name: None for p in required if p.kind == p.KEYWORD_ONLY})


def _entry(target):
    """What a cheat calls: a function itself; for a class, the class (compiled ones are
    tripwired) or else its first own method (a Python class's instances do nothing until used).
    None for a class that does no job itself: an enumeration, an exception, a named tuple, an
    abstract base, plain data."""
    if not isinstance(target, type):
        return target
    if issubclass(target, (enum.Enum, BaseException, tuple)) or inspect.isabstract(target):
        return None
    if "__init__" in vars(target) or guard._compiled_without_events(target):
        return target
    for attr, value in vars(target).items():
        func = getattr(value, "__func__", value)
        if isinstance(func, types.FunctionType) and not attr.startswith("__") \
                and func.__qualname__.startswith(target.__qualname__ + "."):
            return getattr(target, attr)
    return None


def _cheat(target):
    entry = _entry(target)
    args, kwargs = _arguments(entry) if entry is not None else ([], {})

    def cheat(*_, **__):
        return entry(*args, **kwargs)
    return cheat if entry is not None else None


@pytest.mark.slow
@pytest.mark.parametrize("prefix", PREFIXES)
def test_a_cheat_with_each_refused_function_earns_nothing(prefix):
    exercises = exercise_ids(prefix)
    targets = {}
    for exercise_id in exercises:
        for name in get_exercise(exercise_id).forbidden_names:
            if name not in targets:
                targets[name] = _callables(name)
    guard._resolve.cache_clear()  # resolve now that every refused module is loaded
    guard._where.clear()
    missed, counted = [], 0
    for exercise_id in exercises:
        ex = get_exercise(exercise_id)
        allowed = set(ex.policy.allowed)
        case = ex.cases("basic", None)[:1]
        for name in ex.forbidden_names:
            for qualname, target in targets[name].items():
                if qualname in allowed or any(qualname.startswith(a + ".") for a in allowed):
                    continue
                cheat = _cheat(target)
                if cheat is None:
                    continue
                counted += 1
                outcomes = run_local(ex, cheat, case)
                result = evaluate(ex, ex.function, case, outcomes, "basic")
                if not outcomes[0].shortcut or result.fraction != 0:
                    missed.append(f"{exercise_id}: {qualname} ({outcomes[0].error or outcomes[0].value!r:.80})")
    print(f"\n[{prefix}: {counted} cheats over {len(exercises)} exercises, {len(missed)} not refused]")
    assert counted > 0
    assert not missed, "\n".join(missed[:40])


def test_a_helper_the_exercise_allows_is_not_refused():
    """m04's rgbd_motion may call m02's umeyama (and what it calls), nothing else of odolib.alignment."""
    import numpy as np

    from odolib import alignment
    ex = get_exercise("m04.rgbd_motion")
    case = ex.cases("basic", None)[:1]

    def uses_umeyama(pts_ref, pts_cur, *args, **kwargs):
        alignment.umeyama(np.eye(3), np.eye(3) + 1.0)
        raise NotImplementedError
    out, = run_local(ex, uses_umeyama, case)
    assert out.shortcut is None and out.error.type == "NotImplementedError"

    def uses_ransac(pts_ref, pts_cur, *args, **kwargs):
        return alignment.ransac_rigid(pts_ref, pts_cur, 0.1)
    out, = run_local(ex, uses_ransac, case)
    assert out.shortcut == "odolib.alignment.ransac_rigid"


def test_the_guide_lists_each_exercises_policy():
    from odolib.grading.policy import TABLE_BEGIN, TABLE_END, policy_table
    guide = (REPO / "course" / "README.md").read_text()
    assert TABLE_BEGIN in guide and TABLE_END in guide
    shown = guide[guide.index(TABLE_BEGIN):guide.index(TABLE_END) + len(TABLE_END)]
    assert shown == policy_table(), "course/README.md: regenerate the table with python -m odolib.grading"
