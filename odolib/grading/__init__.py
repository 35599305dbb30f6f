"""Grading helpers of the course: ``check(exercise_id, fn, cases=..., seed=...)``.

Test cells of the exercise notebooks call :func:`check`; the registry of exercises lives in the
modules ``odolib.grading.mNN`` (one per course module), imported on first use.
"""

from .core import (Case, CheckFailed, CheckResult, Exercise, Mistake, check, exercise_ids, get_exercise,
                   register)

__all__ = ["Case", "CheckFailed", "CheckResult", "Exercise", "Mistake", "check", "exercise_ids", "get_exercise",
           "register"]
