"""Hidden cases: they live with the instructor, never in the installed package or the release.

The hidden case groups of the exercises are generator functions in a folder of modules
``m00.py``, ``m01.py``, ... -- in the course repository ``course/hidden/``, next to the
instructor's nbgrader configuration. Each module defines ``HIDDEN``, a dict from exercise id to
``{group: generator}``, e.g. ``{"m00.se2": {"hidden": se2_hidden}}``; a generator takes a
``numpy.random.Generator`` and returns a list of :class:`~odolib.grading.core.Case`. A group
named :data:`GRADED_BASIC` replaces the public cases of the visible test cell when the grader
grades it.

Who reads them:

* the **grader** (:mod:`odolib.autograde.trusted`) loads the folder configured for the course
  and generates every hidden case in its own process, with a seed derived from the course
  secret and the student id (:class:`Context`); the student's kernel never sees the folder;
* a **self-study reader** who runs a solution notebook from a clone of the course: there the
  folder is found by looking upwards from the working directory (or through
  ``$ODOLIB_HIDDEN_CASES``), and the hidden test cells run with the public seeds written in them.

A student's environment (the installed ``odolib`` and the released exercises) has no such
folder, so ``check(..., cases="hidden")`` there says that hidden tests run when the instructor
grades.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["HIDDEN_ENV", "GRADED_BASIC", "hidden_dir", "load_hidden", "warm_hidden", "missing_group_message", "Context", "context", "using"]

#: Environment variable naming the folder of hidden case modules.
HIDDEN_ENV = "ODOLIB_HIDDEN_CASES"
#: The group that replaces an exercise's public "basic" cases when the grader grades them: the
#: exercises fed a whole sequence (lidar_odometry, ekf_fusion) are graded on data generated from
#: the course secret even in their visible test cell, since the public data's ground truth is on
#: every student's disk.
GRADED_BASIC = "basic (graded)"

_loaded: dict[tuple[str, str], bool] = {}
_modules: dict[tuple[str, str], object] = {}
_folder_override: list[Path] = []


def hidden_dir() -> Path | None:
    """The folder of hidden case modules: the one set by :func:`using` (the grader), else
    ``$ODOLIB_HIDDEN_CASES``, else ``course/hidden`` in the working directory or a parent of
    it; None if there is none (a student's environment)."""
    if _folder_override:
        return _folder_override[-1]
    env = os.environ.get(HIDDEN_ENV)
    if env:
        return Path(env) if Path(env).is_dir() else None
    here = Path.cwd().resolve()
    for folder in (here, *here.parents):
        for candidate in (folder / "course" / "hidden", folder / "hidden" if folder.name == "course" else None):
            if candidate is not None and (candidate / "__init__.py").is_file():
                return candidate
    return None


def load_hidden(module: str, folder: Path | None = None) -> bool:
    """Register the hidden groups of course module ``module`` (``"m02"``) from ``folder``
    (default :func:`hidden_dir`); returns False if there are none."""
    folder = folder or hidden_dir()
    if folder is None:
        return False
    path = Path(folder) / f"{module}.py"
    key = (str(Path(folder).resolve()), module)
    if key in _loaded:
        return _loaded[key]
    if not path.is_file():
        _loaded[key] = False
        return False
    from .core import get_exercise
    name = f"odolib_hidden_{module}_{hashlib.sha1(key[0].encode()).hexdigest()[:8]}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    for exercise_id, groups in getattr(mod, "HIDDEN", {}).items():
        get_exercise(exercise_id).groups.update(groups)
    _loaded[key] = True
    _modules[key] = mod
    return True


def warm_hidden(module: str, folder: Path | None = None) -> bool:
    """Call ``warm_cache()`` of hidden module ``module`` (``"m03"``) of ``folder`` (default
    :func:`hidden_dir`) if it defines one: it fills the caches its generators read in the current
    :func:`context` (public seeds outside the grader). Returns whether there was one to call."""
    folder = folder or hidden_dir()
    if folder is None or not load_hidden(module, folder):
        return False
    fill = getattr(_modules[(str(Path(folder).resolve()), module)], "warm_cache", None)
    if fill is None:
        return False
    fill()
    return True


def missing_group_message(ex, group: str) -> str:
    """The error for a group that is not there: a hidden group in a student's environment,
    or a name that does not exist."""
    if group != "basic" and hidden_dir() is None:
        return (f"cases: the {group!r} cases of {ex.id} are not part of a student's environment: hidden "
                f"tests run when your instructor grades the notebook (the visible tests, cases='basic', "
                f"are the same kinds of cases)")
    return f"cases: {ex.id} has no case group {group!r}; use one of {sorted(ex.groups)}"


@dataclass(frozen=True)
class Context:
    """What a hidden generator may ask of the grader.

    secret: the course secret (bytes; None outside the grader); student: the student id;
    cache_dir: a folder of the grader's own for costly generated data (hidden sequences and
    their reference results), never shown to a kernel.
    """

    secret: bytes | None = None
    student: str | None = None
    cache_dir: Path | None = None
    variants: int = 4

    def seed(self, *labels: object) -> int | None:
        """A seed from the course secret and ``labels`` (not the student: shared by the class),
        or None without a secret."""
        if self.secret is None:
            return None
        text = "\0".join(str(label) for label in labels).encode()
        return int.from_bytes(hmac.new(self.secret, text, hashlib.sha256).digest()[:8], "big") >> 1

    def student_seed(self, *labels: object) -> int | None:
        """A seed from the course secret, the student id and ``labels``, or None."""
        return None if self.secret is None else self.seed("student", self.student, *labels)


_context: list[Context] = [Context()]


def context() -> Context:
    """The context of the hidden generators now running (empty outside the grader)."""
    return _context[-1]


@contextlib.contextmanager
def using(ctx: Context, folder: Path | None = None):
    """Run the block with ``ctx`` as the generators' context and ``folder`` as the hidden cases."""
    _context.append(ctx)
    if folder is not None:
        _folder_override.append(Path(folder))
    try:
        yield ctx
    finally:
        _context.pop()
        if folder is not None:
            _folder_override.pop()
