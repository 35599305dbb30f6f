"""The exercise registry itself, for every module: the reference passes its own cases, every
known mistake is caught and diagnosed by some case, and every graded function of the notebooks
is registered."""

from __future__ import annotations

import copy
import re

import nbformat
import pytest

from odolib.grading import CheckFailed, check, exercise_ids, get_exercise
from odolib.grading.policy import Policy
from odolib.grading.hidden import load_hidden

from ._nbgrader import nbg
from .conftest import MODULES, REPO

PREFIXES = sorted({m.split("_", 1)[0] for m in MODULES})
IDS = [i for p in PREFIXES for i in exercise_ids(p)]
HIDDEN = REPO / "course" / "hidden"
for _prefix in PREFIXES:  # the instructor's hidden groups, so that every group is checked
    load_hidden(_prefix, HIDDEN)


def _unguarded(ex):
    ex2 = copy.copy(ex)
    ex2.shortcuts = []
    ex2.policy = Policy()
    return ex2


@pytest.fixture
def unguarded(monkeypatch):
    """Run checks without the shortcut guard (the mistake models reuse the reference)."""
    from odolib.grading import core
    registry = dict(core._REGISTRY)
    for k, ex in registry.items():
        monkeypatch.setitem(core._REGISTRY, k, _unguarded(ex))
    return core._REGISTRY


@pytest.mark.parametrize("exercise_id", IDS)
def test_reference_passes_all_groups(exercise_id, unguarded):
    ex = get_exercise(exercise_id)
    for group in ex.groups:
        check(exercise_id, ex.reference, cases=group, seed=123, quiet=True)


@pytest.mark.parametrize("exercise_id", IDS)
def test_every_known_mistake_is_caught_and_diagnosed(exercise_id, unguarded):
    ex = get_exercise(exercise_id)
    for mistake in ex.mistakes:
        if mistake.wrong is None:
            continue
        caught = False
        for group in ex.groups:
            try:
                check(exercise_id, mistake.wrong, cases=group, seed=123, quiet=True)
            except CheckFailed as exc:
                caught = True
                if mistake.message in str(exc):
                    break
        else:
            pytest.fail(f"{exercise_id}: mistake not diagnosed in any group: {mistake.message!r}"
                        + ("" if caught else " (not even caught)"))


@pytest.mark.parametrize("module", MODULES)
def test_graded_functions_are_registered_and_checked(module):
    prefix = module.split("_", 1)[0]
    registered = {get_exercise(i).function for i in exercise_ids(prefix)}
    for path in sorted((REPO / "solutions" / module).glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        tests = "\n".join(c.source for c in nb.cells if nbg(c).get("grade") and c.cell_type == "code")
        for cell in nb.cells:
            if nbg(cell).get("solution") and cell.cell_type == "code":
                for fn in re.findall(r"^def (\w+)\(", cell.source, flags=re.M):
                    assert fn in registered, f"{fn} has no exercise in odolib.grading.{prefix}"
                    assert re.search(rf'check\("{prefix}\.{fn}", {fn}\b', tests), f"no visible check of {fn}"
                    assert re.search(rf'check\("{prefix}\.{fn}", {fn}, cases="hidden"', tests), \
                        f"no hidden check of {fn}"
