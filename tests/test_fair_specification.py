"""A fair specification: what the checks hold a student to is written where the student reads.

* Every case that expects an exception (``Case.raises``), in every group -- the public ones and
  the instructor's hidden ones -- names the words of the stub's docstring that state it
  (``Case.rule``), and those words are in the docstring of the graded function as the student
  receives it. A case may carry a rule for another behaviour (an edge case) too; then the same
  holds.
* The shortcut policy is stated in the notebook: every ``odolib`` module an exercise refuses is
  named in the notebook's text (``odolib`` itself where the whole library is refused), and every
  job whose third-party code is refused is named with the words of :data:`JOB_WORDS`.
"""

from __future__ import annotations

import ast
import re

import nbformat
import pytest

from odolib.grading import exercise_ids, get_exercise
from odolib.grading.hidden import GRADED_BASIC, Context, load_hidden, using

from ._nbgrader import nbg
from .conftest import MODULES, REPO

HIDDEN = REPO / "course" / "hidden"
PREFIXES = {m.split("_", 1)[0]: m for m in MODULES}
#: How the notebooks name each job of odolib.grading.policy.JOBS (any one of the words).
JOB_WORDS = {
    "rotations": ("rotation",), "matrix inverse": ("inverse", "inv"), "trajectory metrics": ("evo",),
    "geodesy": ("pymap3d", "geodesy"), "numerical integration": ("integrat",),
    "rigid alignment": ("alignment", "estimateaffine3d", "procrustes"), "robust fitting": ("ransac",),
    "nearest neighbours": ("k-d tree", "ckdtree", "nearest"), "point cloud registration": ("kiss-icp", "open3d"),
    "voxel filters": ("voxel",), "motion compensation": ("deskew", "motion compensation"), "normals": ("normal",), "camera models": ("projectpoints", "camera"),
    "descriptor matching": ("bfmatcher", "match"), "epipolar geometry": ("findessentialmat", "essential"),
    "pose solvers": ("pnp", "solver", "estimateaffine3d"), "image interpolation": ("remap", "interpolat"),
    "image alignment": ("findtransformecc", "alignment"), "Kalman filters": ("filterpy", "kalman"),
    "orientation filters": ("ahrs",), "Mahalanobis distance": ("mahalanobis",),
    "automatic differentiation": ("differentiation", "jax", "sympy"),
    "pose graph optimisation": ("gtsam", "pose graph"), "occupancy mapping": ("octomap", "bresenham"),
    "place recognition": ("map_closures", "map-closures", "scan context"),
}


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text.replace("`", "")).strip().lower()


def _notebooks(module: str):
    return [nbformat.read(p, as_version=4) for p in sorted((REPO / "solutions" / module).glob("*.ipynb"))]


def _docstrings(module: str) -> dict[str, str]:
    out = {}
    for nb in _notebooks(module):
        for cell in nb.cells:
            if cell.cell_type == "code" and nbg(cell).get("solution"):
                for node in ast.parse(cell.source).body:
                    if isinstance(node, ast.FunctionDef):
                        out[node.name] = ast.get_docstring(node) or ""
    return out


def _all_cases(exercise_id: str):
    ex = get_exercise(exercise_id)
    ctx = Context(secret=b"fair-specification-test-secret-0123456789", student="student-a",
                  cache_dir=REPO / ".grader-cache-tests", variants=2)
    with using(ctx, HIDDEN):
        for group in list(ex.groups):
            if exercise_id in ("m03.lidar_odometry", "m05.ekf_fusion") and group != "basic":
                continue  # whole sequences: no case expects an exception (they cost a minute to make)
            for seed in (1, 2):
                for case in ex.cases(group, seed):
                    yield group, case


@pytest.mark.parametrize("prefix", sorted(PREFIXES))
def test_every_expected_exception_is_stated_in_the_docstring(prefix):
    load_hidden(prefix, HIDDEN)
    docs = _docstrings(PREFIXES[prefix])
    problems = []
    for exercise_id in exercise_ids(prefix):
        ex = get_exercise(exercise_id)
        doc = _norm(docs.get(ex.function, ""))
        assert doc, f"{ex.function}: no docstring in solutions/{PREFIXES[prefix]}"
        for group, case in _all_cases(exercise_id):
            if case.raises is not None and not case.rule:
                problems.append(f"{exercise_id} [{group}] {case.description!r}: expects {case.raises.__name__} "
                                f"but names no rule of the docstring")
            elif case.rule and _norm(case.rule) not in doc:
                problems.append(f"{exercise_id} [{group}] {case.description!r}: rule {case.rule!r} is not in the "
                                f"docstring of {ex.function}")
    assert not problems, "\n".join(dict.fromkeys(problems))


@pytest.mark.parametrize("prefix", sorted(PREFIXES))
def test_the_shortcut_policy_is_stated_in_the_notebook(prefix):
    text = _norm("\n".join(c.source for nb in _notebooks(PREFIXES[prefix]) for c in nb.cells
                           if c.cell_type == "markdown" or (c.cell_type == "code" and nbg(c).get("solution"))))
    problems = []
    for exercise_id in exercise_ids(prefix):
        policy = get_exercise(exercise_id).policy
        for module in policy.modules:
            if _norm(module) not in text:
                problems.append(f"{exercise_id}: the refused module {module} is not named in the notebook")
        for job in policy.jobs:
            if not any(word in text for word in JOB_WORDS[job]):
                problems.append(f"{exercise_id}: the refused job {job!r} is not named ({JOB_WORDS[job]})")
        for name in policy.allowed:
            if _norm(name.rsplit(".", 1)[-1]) not in text:
                problems.append(f"{exercise_id}: the allowed {name} is not named")
    assert not problems, "\n".join(problems)


def test_graded_basic_groups_exist_only_for_whole_sequence_exercises():
    for prefix in PREFIXES:
        load_hidden(prefix, HIDDEN)
    having = sorted(i for p in PREFIXES for i in exercise_ids(p) if GRADED_BASIC in get_exercise(i).groups)
    assert having == ["m03.lidar_odometry", "m05.ekf_fusion"]
