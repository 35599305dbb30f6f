"""The kernel's side of a check verified by the grader (see :mod:`odolib.autograde.trusted`).

While a notebook is autograded, the grader does not trust a test cell to report its own
result: it generates the cases itself, writes their inputs into a request file, and has the
kernel run ``serve(request)``. This calls the student's function on each case (deep copies of
the inputs, under the shortcut guard, within the check's time budget, printing and warnings
collected) and writes what happened -- values, exceptions, shortcuts, timeouts -- as plain data
(:mod:`odolib.grading.wire`) into the result file the request names. The grader reads it and
judges every outcome in its own process.

Nothing here decides a grade: a kernel that patches this module only changes what its
function's outputs are said to be, which is what it could do by returning them.
"""

from __future__ import annotations

from pathlib import Path

from . import wire
from .core import Outcome, call_student
from .guard import resolve
from .limits import Budget

__all__ = ["serve", "outcome_to_plain", "outcome_from_plain", "RESULT_LIMIT"]

#: Largest result file the runner writes [bytes] (a larger return value is sent as a placeholder).
RESULT_LIMIT = 64 * 1024 * 1024


def _namespace() -> dict:
    try:
        from IPython import get_ipython
        shell = get_ipython()
        if shell is not None:
            return shell.user_ns
    except ImportError:
        pass
    import __main__
    return vars(__main__)


def outcome_to_plain(out: Outcome) -> dict:
    """An outcome as a dict of plain data (the value stays as it is, for the wire)."""
    error = None if out.error is None else {"type": out.error.type, "bases": list(out.error.bases),
                                             "message": out.error.message, "where": out.error.where}
    return {"value": out.value, "error": error, "shortcut": out.shortcut, "timeout": out.timeout,
            "mutated": out.mutated, "printed": out.printed, "warnings": list(out.warnings), "ran": out.ran}


def outcome_from_plain(plain) -> Outcome:
    """The Outcome of a dict read from the kernel (unknown or malformed fields are dropped)."""
    from .core import ErrorInfo

    if not isinstance(plain, dict):
        return Outcome(error=ErrorInfo("ResultError", ("odolib.ResultError",), "your kernel sent no result"))
    error = plain.get("error")
    info = None
    if isinstance(error, dict):
        bases = error.get("bases")
        info = ErrorInfo(str(error.get("type", "Exception"))[:100],
                         tuple(str(b)[:200] for b in bases) if isinstance(bases, (list, tuple)) else (),
                         str(error.get("message", ""))[:2000], str(error.get("where", ""))[:300])
    warnings = plain.get("warnings")
    return Outcome(value=plain.get("value"), error=info,
                   shortcut=str(plain["shortcut"])[:200] if plain.get("shortcut") else None,
                   timeout=plain.get("timeout") is True,
                   mutated=str(plain["mutated"])[:100] if plain.get("mutated") else None,
                   printed=str(plain.get("printed", ""))[:4000],
                   warnings=tuple(str(w)[:300] for w in warnings[:5]) if isinstance(warnings, list) else (),
                   ran=plain.get("ran") is not False)


def serve(request: str) -> None:
    """Run the cases of the grader's ``request`` file and write the outcomes (see module docstring)."""
    req = wire.load(Path(request), records=True)
    name = req["function"]
    fn = _namespace().get(name)
    outcomes: list[dict] = []
    if not callable(fn):
        result = {"missing": True, "outcomes": []}
    else:
        forbidden = resolve(list(req["forbidden"]), list(req.get("allowed", ())))
        budget = Budget(req["time_limit"])
        for args, kwargs in req["cases"]:
            if outcomes and (outcomes[-1]["timeout"] or outcomes[-1]["shortcut"]):
                outcomes.append(outcome_to_plain(Outcome(ran=False)))
                continue
            out = call_student(fn, tuple(args), dict(kwargs), budget, forbidden, capture=True)
            outcomes.append(outcome_to_plain(out))
        result = {"missing": False, "outcomes": outcomes}
    wire.dump(result, Path(req["result"]), max_bytes=RESULT_LIMIT)
