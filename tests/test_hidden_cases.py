"""Hidden cases live with the instructor, and are the student's own.

* The environment a student gets -- the installed package (built as a wheel, as pip would
  install it) and the released notebooks, without the course folder -- yields no hidden case:
  no exercise has a hidden group there, ``check(..., cases="hidden")`` says that hidden tests
  run when the instructor grades, and neither the package nor the release contains a hidden
  generator, seed or marker.
* With the course secret, the grader's hidden cases differ between two students in every case
  (each input is drawn from the student's seed; only cases of invalid input may coincide),
  repeat exactly for the same student (a regrade), and change with the secret.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from odolib.autograde.trusted import CheckCall, cases_for
from odolib.grading import exercise_ids, get_exercise
from odolib.grading.hidden import GRADED_BASIC, Context, load_hidden

from .conftest import MODULES, REPO, tool_env

HIDDEN = REPO / "course" / "hidden"
PREFIXES = sorted({m.split("_", 1)[0] for m in MODULES})
#: whole-sequence exercises draw a pooled drive (tested on its own below); their other inputs vary
POOLED = {"m03.lidar_odometry"}


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=True))
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        return type(a) is type(b) and all(_same(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b


def _ctx(student: str, secret: bytes = b"test-secret-of-a-course-0123456789abcdef") -> Context:
    return Context(secret=secret, student=student, cache_dir=REPO / ".grader-cache-tests", variants=2)


def _hidden_calls(prefix: str):
    load_hidden(prefix, HIDDEN)
    for exercise_id in exercise_ids(prefix):
        if exercise_id in POOLED:
            continue
        ex = get_exercise(exercise_id)
        for group in ex.groups:
            if group != "basic":
                yield CheckCall(exercise_id, ex.function, ("basic",) if group == GRADED_BASIC else (group,), 7)


@pytest.mark.parametrize("prefix", PREFIXES)
def test_hidden_cases_are_per_student_and_reproducible(prefix):
    problems = []
    for call in _hidden_calls(prefix):
        _, alice, _ = cases_for(call, _ctx("alice"), HIDDEN)
        _, again, _ = cases_for(call, _ctx("alice"), HIDDEN)
        _, bob, _ = cases_for(call, _ctx("bob"), HIDDEN)
        _, other, _ = cases_for(call, _ctx("alice", b"another-course-secret-0123456789abcdef"), HIDDEN)
        assert len(alice) == len(again) == len(bob) and alice, call
        for a, r, b, o in zip(alice, again, bob, other):
            if not (_same(a.args, r.args) and _same(a.kwargs, r.kwargs)):
                problems.append(f"{call.exercise} {call.groups}: {a.description!r} changes on a regrade")
            if a.raises is None and _same(a.args, b.args) and _same(a.kwargs, b.kwargs):
                problems.append(f"{call.exercise} {call.groups}: {a.description!r} is the same for two students")
            if a.raises is None and _same(a.args, o.args) and _same(a.kwargs, o.kwargs):
                problems.append(f"{call.exercise} {call.groups}: {a.description!r} does not change with the secret")
    assert not problems, "\n".join(problems)


def test_hidden_drive_variants_differ_between_cells_and_spread_over_students(monkeypatch):
    """lidar_odometry: each student's two cells get two different drives of the course's pool."""
    load_hidden("m03", HIDDEN)
    seen_seeds = []
    import odolib.grading.exercises.m03 as m03

    def fake(seed, cache):  # the drive itself is tested in test_lidar_odometry; only its seed here
        seen_seeds.append(seed)
        return [np.zeros((10, 3))] * 3, np.tile(np.eye(4), (3, 1, 1)), 0.1, "a drive"
    hidden_module = next(m for name, m in sys.modules.items() if name.startswith("odolib_hidden_m03"))
    monkeypatch.setattr(hidden_module, "held_back_drive", fake)
    ex = get_exercise("m03.lidar_odometry")
    per_student = {}
    for student in [f"s{i}" for i in range(12)]:
        ctx = Context(secret=b"pool-secret-0123456789abcdef0123456789", student=student, variants=4)
        seen_seeds.clear()
        for call in (CheckCall(ex.id, ex.function, ("basic",)), CheckCall(ex.id, ex.function, ("hidden",), 3707)):
            cases_for(call, ctx, HIDDEN)
        per_student[student] = tuple(seen_seeds)
    assert all(len(set(s)) == 2 for s in per_student.values()), "the two cells share a drive"
    assert len({seed for s in per_student.values() for seed in s}) == 4, "the pool of 4 is not used"
    assert m03.held_back_drive is not fake


@pytest.fixture(scope="module")
def student_environment(tmp_path_factory):
    """The installed package as a student gets it (a wheel of the project, unpacked) and the release."""
    tmp = tmp_path_factory.mktemp("student-env")
    wheels = tmp / "wheels"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                           "-w", str(wheels), str(REPO)], capture_output=True, text=True, env=tool_env(), timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    wheel = next(wheels.glob("odolib-*.whl"))
    site = tmp / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    work = tmp / "home" / "exercises"
    shutil.copytree(REPO / "exercises", work)
    return dict(site=site, work=work, wheel=wheel)


STUDENT_PROBE = r"""
import json, sys
import odolib
from odolib.grading import check, exercise_ids, get_exercise
from odolib.grading.hidden import hidden_dir
out = {"odolib": odolib.__file__, "hidden_dir": str(hidden_dir()), "groups": {}, "messages": {}}
for prefix in sys.argv[1:]:
    for exercise_id in exercise_ids(prefix):
        ex = get_exercise(exercise_id)
        out["groups"][exercise_id] = sorted(ex.groups)
        try:
            check(exercise_id, ex.reference, cases="hidden", quiet=True)
            out["messages"][exercise_id] = "RAN"
        except ValueError as exc:
            out["messages"][exercise_id] = str(exc)
print(json.dumps(out))
"""


def test_a_students_environment_yields_no_hidden_case(student_environment):
    env = tool_env(PYTHONPATH=str(student_environment["site"]))
    env.pop("ODOLIB_HIDDEN_CASES", None)
    proc = subprocess.run([sys.executable, "-c", STUDENT_PROBE, *PREFIXES], cwd=student_environment["work"] / MODULES[0],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["odolib"].startswith(str(student_environment["site"])), "the probe did not use the wheel"
    assert out["hidden_dir"] == "None"
    assert out["groups"] and all(groups == ["basic"] for groups in out["groups"].values()), out["groups"]
    assert all("not part of a student's environment" in m for m in out["messages"].values()), out["messages"]


def test_neither_the_package_nor_the_release_holds_hidden_cases(student_environment):
    with zipfile.ZipFile(student_environment["wheel"]) as z:
        names = z.namelist()
        text = "\n".join(z.read(n).decode(errors="replace") for n in names if n.endswith(".py"))
    assert not any(n.startswith("course/") or "/hidden/" in n for n in names), names
    assert "HIDDEN = {" not in text and "def _se2_hidden" not in text and "GROUP_SEEDS" not in text
    release = "\n".join(p.read_text() for p in (student_environment["work"]).rglob("*.ipynb"))
    assert "BEGIN HIDDEN TESTS" not in release and 'cases="hidden"' not in release
    for m in MODULES:  # the hidden cells' seeds of the source notebooks appear nowhere in the release
        source = "\n".join(p.read_text() for p in (REPO / "solutions" / m).glob("*.ipynb"))
        for seed in set(__import__("re").findall(r'cases=\\"(?:hidden|consistency)\\", seed=(\d+)', source)):
            assert f"seed={seed}" not in release
