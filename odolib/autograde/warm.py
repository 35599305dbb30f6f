"""Fill the grading caches before grading: ``python -m odolib.autograde.warm``.

Some checks compare the student's result with a costly peer run (m03 grades ``lidar_odometry``
against KISS-ICP's drift on the same scans). Those results are cached next to the data; the
grading sandbox mounts the data read-only, so a cache that is not filled beforehand is
recomputed in every submission's kernel. ``make data`` runs this after generating the sequences.
A grading module opts in by defining ``warm_cache()``.
"""

from __future__ import annotations

import importlib
import pkgutil
import time

import odolib.grading.exercises as exercises


def warm(modules: list[str] | None = None) -> dict[str, float]:
    """Call ``warm_cache()`` of every grading module ``mNN`` that has one; return seconds each."""
    names = modules or sorted(m.name for m in pkgutil.iter_modules(exercises.__path__)
                              if m.name[:1] == "m" and m.name[1:3].isdigit())
    seconds = {}
    for name in names:
        module = importlib.import_module(f"odolib.grading.exercises.{name}")
        fill = getattr(module, "warm_cache", None)
        if fill is None:
            continue
        start = time.perf_counter()
        fill()
        seconds[name] = time.perf_counter() - start
    return seconds


if __name__ == "__main__":
    for name, s in warm().items():
        print(f"grading cache: {name} ready ({s:.0f} s)")
