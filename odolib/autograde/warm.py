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

import odolib.grading.exercises as exercises
from odolib.grading.hidden import warm_hidden


def warm(modules: list[str] | None = None) -> dict[str, float]:
    """Call ``warm_cache()`` of every grading module ``mNN`` and of its hidden case module where
    they define one; return the seconds each module took."""
    names = modules or sorted(m.name for m in pkgutil.iter_modules(exercises.__path__)
                              if m.name[:1] == "m" and m.name[1:3].isdigit())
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


if __name__ == "__main__":
    for name, s in warm().items():
        print(f"grading cache: {name} ready ({s:.0f} s)")
