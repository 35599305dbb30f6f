"""The shortcut guard: detect calls to forbidden functions while the student's function runs.

An exercise lists what may not be used for its job: the reference implementation in ``odolib``
and library shortcuts such as ``cv2.estimateAffine3D``. The guard installs a profile hook
(``sys.setprofile`` and ``threading.setprofile``) for the duration of the student's call, which
sees every Python function call (by its code object, so aliases such as
``from odolib.alignment import umeyama as u`` are caught) and every call of a compiled function
(by module and qualified name). The first forbidden call is recorded and a ``ShortcutUsed``
exception is raised into the student's code; the check fails with a message naming the function
even if the student's code catches the exception.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import sys
import threading
import types
from dataclasses import dataclass, field

__all__ = ["ShortcutUsed", "Forbidden", "resolve", "guard"]


class ShortcutUsed(BaseException):
    """Raised into the student's code at a forbidden call (a BaseException, not caught by
    ``except Exception``)."""

    def __init__(self, name: str):
        super().__init__(name)
        self.name = name


@dataclass
class Forbidden:
    """The resolved set of forbidden callables: Python code objects and compiled-function keys."""

    codes: dict = field(default_factory=dict)      # id(code object) -> dotted name
    keep: list = field(default_factory=list)       # the code objects, kept alive while guarded
    swaps: list = field(default_factory=list)      # (dotted name, compiled object) replaced by a tripwire
    c_keys: dict = field(default_factory=dict)     # (module, qualname) -> dotted name

    def __bool__(self) -> bool:
        return bool(self.codes or self.c_keys or self.swaps)


def _import_longest(dotted: str):
    """Import the longest importable module prefix of ``dotted``; return (object, found)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        modname = ".".join(parts[:i])
        try:
            obj = importlib.import_module(modname)
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None, False
        return obj, True
    return None, False


def _add(target, name: str, out: Forbidden) -> None:
    target = inspect.unwrap(target) if callable(target) else target
    if isinstance(target, (staticmethod, classmethod)):
        target = target.__func__
    if isinstance(target, types.MethodType):
        target = target.__func__
    if isinstance(target, types.FunctionType):
        out.codes[id(target.__code__)] = name
        out.keep.append(target.__code__)
        return
    if isinstance(target, type):
        for attr, value in vars(target).items():
            if isinstance(value, (types.FunctionType, staticmethod, classmethod)):
                _add(value, f"{name}.{attr}", out)
            elif callable(value) and not isinstance(value, type):
                qual = getattr(value, "__qualname__", None)
                if qual:
                    out.c_keys[(getattr(value, "__module__", None) or target.__module__, qual)] = name
        # compiled classes: calls of their methods are reported as c_calls; the class itself is
        # swapped for a tripwire where the student's code can reach it (Cython classes and
        # functions emit no profile events at all)
        out.c_keys[(target.__module__, target.__qualname__)] = name
        out.swaps.append((name, target))
        return
    qual = getattr(target, "__qualname__", None) or getattr(target, "__name__", None)
    if qual is not None:
        out.c_keys[(getattr(target, "__module__", None), qual)] = name
    if not isinstance(target, types.BuiltinFunctionType):  # e.g. a Cython function
        out.swaps.append((name, target))


def resolve(names: list[str]) -> Forbidden:
    """Resolve dotted names (``"cv2.estimateAffine3D"``, ``"odolib.alignment.umeyama"``,
    ``"scipy.spatial.cKDTree"``) to a Forbidden set. Names whose package is not installed are
    skipped: a student cannot call them either."""
    out = Forbidden()
    for name in names:
        obj, found = _import_longest(name)
        if found and obj is not None:
            _add(obj, name, out)
    return out


class _Hook:
    def __init__(self, forbidden: Forbidden):
        self.codes = forbidden.codes
        self.c_keys = forbidden.c_keys
        self.violation: str | None = None

    def __call__(self, frame, event, arg):
        if event == "call":
            name = self.codes.get(id(frame.f_code))
            if name is not None:
                self._hit(name)
        elif event == "c_call":
            key = (getattr(arg, "__module__", None), getattr(arg, "__qualname__", None))
            name = self.c_keys.get(key)
            if name is None:
                owner = getattr(arg, "__self__", None)
                if owner is not None and not isinstance(owner, types.ModuleType):
                    cls = owner if isinstance(owner, type) else type(owner)
                    name = self.c_keys.get((cls.__module__, cls.__qualname__))
            if name is not None:
                self._hit(name)

    def _hit(self, name: str):
        if self.violation is None:
            self.violation = name
        raise ShortcutUsed(name)


def _tripwire(hook: "_Hook", name: str):
    def forbidden(*args, **kwargs):
        hook._hit(name)
    forbidden.__name__ = name.rsplit(".", 1)[-1]
    return forbidden


def _swap_in(forbidden: Forbidden, hook: "_Hook", namespaces) -> list:
    """Replace each compiled forbidden object by a tripwire in every loaded module and in the
    given namespaces (the student's globals); return what to restore."""
    restore = []
    for name, obj in forbidden.swaps:
        attr = getattr(obj, "__name__", None)
        wire = _tripwire(hook, name)
        dicts = [vars(m) for m in list(sys.modules.values()) if m is not None and hasattr(m, "__dict__")]
        for d in dicts:
            if attr is not None and d.get(attr) is obj:
                restore.append((d, attr, obj))
                d[attr] = wire
        for ns in namespaces:
            if isinstance(ns, dict):
                for key, value in list(ns.items()):
                    if value is obj:
                        restore.append((ns, key, obj))
                        ns[key] = wire
            else:  # a closure cell of the student's function
                try:
                    if ns.cell_contents is obj:
                        restore.append((ns, None, obj))
                        ns.cell_contents = wire
                except ValueError:  # an empty cell
                    pass
    return restore


@contextlib.contextmanager
def guard(forbidden: Forbidden, namespaces=()):
    """Run the block with the profile hook (and compiled shortcuts swapped for tripwires in the
    loaded modules and ``namespaces``); yields the hook, whose ``violation`` is the first
    forbidden name called (or None)."""
    hook = _Hook(forbidden)
    if not forbidden:
        yield hook
        return
    restore = _swap_in(forbidden, hook, namespaces)
    old_profile = sys.getprofile()
    old_thread_profile = getattr(threading, "_profile_hook", None)
    sys.setprofile(hook)
    threading.setprofile(hook)
    try:
        yield hook
    finally:
        sys.setprofile(old_profile)
        threading.setprofile(old_thread_profile)
        for d, key, obj in reversed(restore):
            if key is None:
                d.cell_contents = obj
            else:
                d[key] = obj
