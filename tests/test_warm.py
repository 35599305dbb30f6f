"""The grading caches are filled before grading: the course's held-back drives (from its secret)
by ``warm_course`` (which ``shard.grade`` runs before its workers start), the public one by
``make data``."""

from __future__ import annotations

import pytest

from odolib.autograde.warm import main, warm_course
from odolib.grading.hidden import Context

from ._nbgrader import GRADER_CACHE, TEST_SECRET, make_course

pytestmark = pytest.mark.xdist_group("grade-m03_icp")   # the drives the m03 grading run reads


def _drive_files(variants: int) -> list:
    from odolib.sim.drives import DRIVE_VERSION
    ctx = Context(secret=TEST_SECRET.encode(), cache_dir=GRADER_CACHE, variants=variants)
    return [GRADER_CACHE / f"m03-drive-{ctx.seed('m03.lidar_odometry', 'drive', k)}-v{DRIVE_VERSION}.npz"
            for k in range(variants)]


def test_warm_course_generates_the_drives_of_the_course_secret(tmp_path, capsys):
    course = make_course(tmp_path, ["m03_icp"])       # variants = 2, cache GRADER_CACHE
    seconds = warm_course(course.root, ["m03"])
    assert set(seconds) == {"m03"}
    files = _drive_files(2)
    assert all(f.is_file() for f in files), files
    assert warm_course(course.root, ["m00"]) == {}     # no hidden data to prepare there
    assert main(["--course", str(course.root), "m03"]) == 0
    assert f"grading cache of {course.root}: m03 ready" in capsys.readouterr().out


def test_warm_course_does_nothing_when_the_grader_does_not_verify_test_cells(tmp_path):
    course = make_course(tmp_path, ["m03_icp"])
    with open(course.root / "nbgrader_config.py", "a") as f:
        f.write("c.TrustedChecks.enabled = False\n")
    assert warm_course(course.root, ["m03"]) == {}
