"""Executing notebooks once per run, and sharing the result with the book build.

``execute(path)`` runs a notebook top to bottom in a fresh ``python3`` kernel with nbclient, in
the notebook's own directory, and stores the executed notebook in the jupyter-cache under
``_build/jupyter_cache`` -- the cache the book build (myst-nb, ``nb_execution_mode = "cache"``)
reads, so ``make book`` after ``make test`` executes nothing again.

Within one test run (one ``PYTEST_XDIST_TESTRUNUID``, shared by all xdist workers) a notebook is
executed once: a per-notebook file lock serialises the callers (the lecture tests and the book
build fixture), and a caller that finds a cache record written by this run gets that result.
Records from earlier runs are never reused by the tests (the library may have changed since).

The cache matches a notebook by the hash of its code cells (source and metadata) and its
kernelspec, so the executed notebook is stored with unchanged cell metadata
(``record_timing=False``: nbclient would otherwise add timestamps to every cell).
"""

from __future__ import annotations

import os
import time
import uuid
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

try:  # POSIX; on Windows the tests run without the cross-process lock
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

CACHE_DIR = Path(__file__).resolve().parents[1] / "_build" / "jupyter_cache"
# One id for the whole run: pytest-xdist gives every worker the same PYTEST_XDIST_TESTRUNUID.
RUN_ID = os.environ.get("PYTEST_XDIST_TESTRUNUID") or uuid.uuid4().hex
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"


@dataclass
class Execution:
    path: Path
    seconds: float
    notebook: nbformat.NotebookNode
    error: str | None
    reused: bool = False  # True when another test of this run had already executed it


def execute(path: Path, timeout: int = 600, cache: bool = True) -> Execution:
    path = Path(path)
    with _lock(path):
        nb = nbformat.read(path, as_version=4)
        if cache:
            earlier = _executed_in_this_run(path, nb)
            if earlier is not None:
                return earlier
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", allow_errors=False,
                                record_timing=False, resources={"metadata": {"path": str(path.parent)}})
        start = time.perf_counter()
        error = None
        try:
            # plots inline, as in JupyterLab (the test environment sets MPLBACKEND=Agg, which shows none)
            client.execute(env={**os.environ, "MPLBACKEND": INLINE_BACKEND})
        except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
            error = str(exc)
        seconds = time.perf_counter() - start
        if cache and error is None:
            _store(path, nb, seconds)
        return Execution(path, seconds, nb, error)


@contextmanager
def _lock(path: Path):
    if fcntl is None:
        yield
        return
    folder = CACHE_DIR / "locks"
    folder.mkdir(parents=True, exist_ok=True)
    name = "-".join(path.resolve().parts[-2:])
    with open(folder / f"{name}.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _executed_in_this_run(path: Path, nb) -> Execution | None:
    try:
        from jupyter_cache import get_cache
    except ImportError:
        return None
    if not (CACHE_DIR / "global.db").exists():
        return None
    try:
        cache = get_cache(str(CACHE_DIR))
        record = cache.match_cache_notebook(nb)
    except KeyError:
        return None
    if record.data.get("run") != RUN_ID:
        return None
    _, merged = cache.merge_match_into_notebook(nb)
    return Execution(path, float(record.data.get("execution_seconds", 0.0)), merged, None, reused=True)


def _store(path: Path, nb, seconds: float) -> None:
    try:
        from jupyter_cache import get_cache
        from jupyter_cache.base import CacheBundleIn
    except ImportError:  # the cache is an optimisation for the book, not needed by the tests
        return
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    error = None
    for attempt in range(5):
        try:
            get_cache(str(CACHE_DIR)).cache_notebook_bundle(
                CacheBundleIn(nb, str(path), data={"execution_seconds": seconds, "run": RUN_ID}),
                check_validity=False, overwrite=True)
            return
        except Exception as exc:  # a concurrent writer holds the SQLite lock: retry
            error = exc
            time.sleep(0.5 * (attempt + 1))
    warnings.warn(f"could not store {path.name} in the execution cache {CACHE_DIR}: {error!r}")
