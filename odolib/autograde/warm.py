"""Fill the grading caches before grading: ``python -m odolib.autograde.warm``.

Some checks compare the student's result with a costly peer run (m03 grades ``lidar_odometry``
against KISS-ICP's drift on the same scans). Those results are cached next to the data; the
grading sandbox mounts the data read-only, so a cache that is not filled beforehand is
recomputed in every submission's kernel. ``make data`` runs this after generating the sequences.
A grading module opts in by defining ``warm_cache()``; so does a hidden case module of the
course (``course/hidden/mNN.py``, found as :func:`odolib.grading.hidden.hidden_dir` finds it),
which fills what its generators read without a course secret (the held-back drive that a solution
notebook's hidden cell grades ``lidar_odometry`` on).
"""

from __future__ import annotations

import importlib
import pkgutil
import time
from pathlib import Path

import odolib.grading.exercises as exercises
from odolib.grading.hidden import warm_hidden


def _modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(exercises.__path__)
                  if m.name[:1] == "m" and m.name[1:3].isdigit())


def warm_course(course_dir: str | Path, modules: list[str] | None = None) -> dict[str, float]:
    """Fill the grader's own cache of a course (``c.TrustedChecks.cache_dir``) with the hidden
    data its students' cases draw from (the ``variants`` held-back drives of m03), generated from
    the course secret; return the seconds each module took. ``shard.grade`` runs this before its
    workers start, so that they do not each generate the same drive."""
    from odolib.grading.hidden import using

    from .shard import load_course_config
    from .trusted import TrustedChecks
    course_dir = Path(course_dir).resolve()
    config = load_course_config(course_dir)
    root = Path(config.get("CourseDirectory", {}).get("root") or course_dir)
    checks = TrustedChecks(config=config)
    if not checks.enabled:
        return {}
    folder = checks.folder(root)
    seconds = {}
    with using(checks.context("", root), folder):
        for name in modules or _modules():
            start = time.perf_counter()
            if warm_hidden(name, folder):
                seconds[name] = time.perf_counter() - start
    return seconds


def warm(modules: list[str] | None = None) -> dict[str, float]:
    """Call ``warm_cache()`` of every grading module ``mNN`` and of its hidden case module where
    they define one; return the seconds each module took."""
    names = modules or _modules()
    seconds = {}
    for name in names:
        module = importlib.import_module(f"odolib.grading.exercises.{name}")
        fill = getattr(module, "warm_cache", None)
        start = time.perf_counter()
        if fill is not None:
            fill()
        if warm_hidden(name) or fill is not None:
            seconds[name] = time.perf_counter() - start
    return seconds


def main(argv: list[str] | None = None) -> int:
    import argparse
    parser = argparse.ArgumentParser(prog="python -m odolib.autograde.warm", description=__doc__.split("\n")[0])
    parser.add_argument("--course", type=Path, help="also fill this course's grader cache (its secret's drives)")
    parser.add_argument("modules", nargs="*", help="course modules, e.g. m03 (default: all)")
    args = parser.parse_args(argv)
    for name, s in warm(args.modules or None).items():
        print(f"grading cache: {name} ready ({s:.0f} s)")
    if args.course is not None:
        for name, s in warm_course(args.course, args.modules or None).items():
            print(f"grading cache of {args.course}: {name} ready ({s:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
