"""Executing notebooks once per run, and sharing the result with the book build.

``execute(path)`` runs a notebook top to bottom in a fresh ``python3`` kernel with nbclient, in
the notebook's own directory, and stores the executed notebook in the jupyter-cache under
``_build/jupyter_cache`` -- the cache the book build (myst-nb, ``nb_execution_mode = "cache"``)
reads, so ``make book`` after ``make test`` executes nothing again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

CACHE_DIR = Path(__file__).resolve().parents[1] / "_build" / "jupyter_cache"


@dataclass
class Execution:
    path: Path
    seconds: float
    notebook: nbformat.NotebookNode
    error: str | None


def execute(path: Path, timeout: int = 600, cache: bool = True) -> Execution:
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", allow_errors=False,
                            resources={"metadata": {"path": str(path.parent)}})
    start = time.perf_counter()
    error = None
    try:
        client.execute()
    except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
        error = str(exc)
    seconds = time.perf_counter() - start
    if cache and error is None:
        _store(path, nb, seconds)
    return Execution(path, seconds, nb, error)


def _store(path: Path, nb, seconds: float) -> None:
    try:
        from jupyter_cache import get_cache
        from jupyter_cache.base import NbBundleIn
    except ImportError:  # the cache is an optimisation for the book, not needed by the tests
        return
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    for attempt in range(5):
        try:
            get_cache(str(CACHE_DIR)).cache_notebook_bundle(
                NbBundleIn(nb, str(path), data={"execution_seconds": seconds}), overwrite=True)
            return
        except Exception:  # a concurrent writer holds the SQLite lock: retry
            time.sleep(0.5 * (attempt + 1))
