"""Sharded grading: ``nbgrader autograde`` of one assignment by N parallel workers.

nbgrader grades the submissions of an assignment one after the other (its issue #174, open
since 2015). This module runs N worker processes on one machine, each grading one student
at a time with nbgrader's own API (``NbGraderAPI.autograde``), all into the same gradebook.
A worker asks for the next student when it is done, so a slow submission does not hold up a
fixed share of the class.

* **SQLite** (one machine): the gradebook is opened with a busy timeout (``?timeout=120`` on
  the URL), so a writer waits for another worker's transaction instead of failing with
  "database is locked"; a student whose grading still fails on a lock is graded again (up
  to ``retries`` times; grading a student again replaces their grades, it never adds rows).
  Every student is graded by exactly one worker, so no two workers write the same rows.
* **PostgreSQL** (several machines, or many workers): set ``NBGRADER_DB_URL=postgresql://...``
  (the course config reads it) and give every machine its share of the class with
  ``--shard K/M``: student ``s`` belongs to share ``crc32(s) % M + 1``, a rule that needs no
  coordination and does not change when students are added. Each machine needs the
  ``submitted/`` folders of its share (a shared file system, or a copy).

The gradebook must exist and know the assignment (``nbgrader generate_assignment``) before
the workers start, so that no two workers create its tables at the same time.

Command line (run in the course folder; ``make autograde ASSIGNMENT=... JOBS=N`` calls it)::

    python -m odolib.autograde.shard m00_foundations --jobs 2 [--shard 1/2] [--force]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import queue
import random
import sys
import time
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["StudentResult", "GradingRun", "grade", "submitted_students", "in_shard", "parse_shard",
           "with_busy_timeout", "load_course_config", "main"]

TRANSIENT = ("database is locked", "database table is locked", "deadlock detected",
             "could not serialize access", "OperationalError")


@dataclass
class StudentResult:
    """How one student's grading went (``log``: nbgrader's log of it)."""

    student: str
    success: bool
    seconds: float
    attempts: int
    worker: int
    error: str = ""
    log: str = ""


@dataclass
class GradingRun:
    """All students of one run, in the order they finished, and the run's wall time [s]."""

    assignment: str
    jobs: int
    seconds: float
    results: list[StudentResult] = field(default_factory=list)

    @property
    def failed(self) -> list[StudentResult]:
        return [r for r in self.results if not r.success]

    def summary(self) -> str:
        n = len(self.results)
        per = self.seconds / n if n else 0.0
        text = (f"{self.assignment}: {n - len(self.failed)} of {n} submissions graded by {self.jobs} "
                f"worker(s) in {self.seconds:.1f} s ({per:.1f} s per submission)")
        if self.failed:
            text += "; FAILED: " + ", ".join(r.student for r in self.failed)
        return text


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"2/3"`` -> (2, 3): the second of three shares of the class."""
    if not text:
        return None
    try:
        index, count = (int(part) for part in text.split("/"))
    except ValueError:
        raise ValueError(f"shard: expected K/M such as 1/2, got {text!r}") from None
    if not 1 <= index <= count:
        raise ValueError(f"shard: expected 1 <= K <= M, got {text!r}")
    return index, count


def in_shard(student: str, shard: tuple[int, int] | None) -> bool:
    """Whether ``student`` belongs to ``shard`` (K, M): ``crc32(student) % M == K - 1``."""
    if shard is None:
        return True
    index, count = shard
    return zlib.crc32(student.encode("utf-8")) % count == index - 1


def with_busy_timeout(db_url: str, seconds: int = 120) -> str:
    """An SQLite URL with a busy timeout (SQLAlchemy passes ``timeout`` to ``sqlite3.connect``)."""
    if db_url.startswith("sqlite") and "timeout=" not in db_url:
        return f"{db_url}{'&' if '?' in db_url else '?'}timeout={seconds}"
    return db_url


def load_course_config(course_dir: Path):
    """The course's ``nbgrader_config.py`` as a traitlets Config (as nbgrader loads it)."""
    from traitlets.config.loader import PyFileConfigLoader

    return PyFileConfigLoader("nbgrader_config.py", path=str(course_dir)).load_config()


def _coursedir(config):
    from nbgrader.coursedir import CourseDirectory

    return CourseDirectory(config=config)


def submitted_students(course_dir: Path, assignment: str, config=None) -> list[str]:
    """Students with a submission of ``assignment`` (``submitted/<student>/<assignment>/``)."""
    coursedir = _coursedir(config if config is not None else load_course_config(course_dir))
    root = Path(coursedir.root)
    submitted = root / coursedir.submitted_directory
    if not submitted.is_dir():
        return []
    return sorted(p.name for p in submitted.iterdir() if (p / assignment).is_dir())


def _check_gradebook(db_url: str, course_id: str, assignment: str) -> None:
    from nbgrader.api import Gradebook, MissingEntry

    with Gradebook(db_url, course_id) as gb:
        try:
            gb.find_assignment(assignment)
        except MissingEntry:
            raise SystemExit(f"the gradebook ({_safe_url(db_url)}) has no assignment {assignment!r}: run "
                             f"`nbgrader generate_assignment {assignment}` first") from None


def _safe_url(db_url: str) -> str:
    """The URL without its password."""
    if "@" in db_url and "://" in db_url:
        scheme, rest = db_url.split("://", 1)
        credentials, host = rest.rsplit("@", 1)
        user = credentials.split(":", 1)[0]
        return f"{scheme}://{user}@{host}"
    return db_url


@dataclass(frozen=True)
class _Settings:
    course_dir: str
    assignment: str
    db_url: str
    force: bool
    retries: int
    env: dict


def _work(worker: int, settings: _Settings, tasks, results) -> None:
    """A worker process: grade the students it takes from ``tasks`` until it gets None."""
    os.chdir(settings.course_dir)
    os.environ.update(settings.env)
    # nbgrader's gradebook code triggers this SQLAlchemy 2 warning on every reuse in one process;
    # it is harmless (the grades are written) and would bury the progress lines
    warnings.filterwarnings("ignore", message=".*not in session, add operation along")
    from nbgrader.apps import NbGraderAPI

    config = load_course_config(Path(settings.course_dir))
    config.CourseDirectory.db_url = settings.db_url
    api = NbGraderAPI(config=config)
    while True:
        student = tasks.get()
        if student is None:
            return
        start = time.perf_counter()
        attempts = 0
        while True:
            attempts += 1
            try:
                out = api.autograde(settings.assignment, student, force=settings.force, create=True)
            except Exception as exc:  # capture_log catches what nbgrader raises; this is a last resort
                out = {"success": False, "error": repr(exc), "log": ""}
            text = f"{out.get('error', '')}\n{out.get('log', '')}"
            if out.get("success") or attempts > settings.retries or not any(t in text for t in TRANSIENT):
                break
            time.sleep(random.uniform(0.5, 2.0) * attempts)
        results.put(StudentResult(student, bool(out.get("success")), time.perf_counter() - start, attempts,
                                  worker, out.get("error", "") or "", out.get("log", "") or ""))


def grade(assignment: str, course_dir: str | Path = ".", jobs: int = 2, shard: tuple[int, int] | None = None,
          students: list[str] | None = None, force: bool = False, db_url: str | None = None, retries: int = 3,
          log_dir: str | Path | None = None, unsandboxed: bool = False, echo=print) -> GradingRun:
    """Autograde ``assignment`` with ``jobs`` parallel workers into one gradebook.

    course_dir: the nbgrader course folder (holds nbgrader_config.py). jobs: worker processes.
    shard: (K, M) to grade only the K-th of M shares of the class (see :func:`in_shard`).
    students: grade only these (default: every student with a submission). force: grade again
    students already autograded. db_url: the gradebook (default: the course config's).
    retries: extra attempts for a student whose grading failed on a database lock.
    log_dir: where each student's nbgrader log is written (default: none).
    unsandboxed: allow grading without the sandbox where it is unavailable.
    echo: progress output (a function taking one line).
    """
    from .sandbox import UNSANDBOXED_ENV, describe_status, status

    course_dir = Path(course_dir).resolve()
    if jobs < 1:
        raise ValueError(f"jobs: expected at least 1 worker, got {jobs}")
    config = load_course_config(course_dir)
    coursedir = _coursedir(config)
    url = with_busy_timeout(db_url or coursedir.db_url)
    env = {UNSANDBOXED_ENV: "1"} if unsandboxed else {}
    st = status()
    if not st.available and not (unsandboxed or os.environ.get(UNSANDBOXED_ENV) == "1"):
        raise SystemExit(f"refusing to grade: {describe_status()}.\nTo grade without the sandbox anyway "
                         "(the students' code then runs with your rights), use `make autograde UNSANDBOXED=1` "
                         f"or set {UNSANDBOXED_ENV}=1.")
    echo(describe_status())
    _check_gradebook(url, coursedir.course_id, assignment)
    names = students if students is not None else submitted_students(course_dir, assignment, config)
    names = [s for s in names if in_shard(s, shard)]
    settings = _Settings(str(course_dir), assignment, url, force, retries, env)
    run = GradingRun(assignment, jobs, 0.0)
    if not names:
        echo(f"{assignment}: no submissions to grade")
        return run
    from .warm import warm_course
    module = assignment.split("_", 1)[0]
    for name, seconds in warm_course(course_dir, [module] if module[1:3].isdigit() else None).items():
        echo(f"grading cache of the course: {name} ready ({seconds:.0f} s)")
    logs = Path(log_dir) if log_dir else None
    if logs is not None:
        logs.mkdir(parents=True, exist_ok=True)
        ignore = logs / ".gitignore"
        if not ignore.exists():
            ignore.write_text("*\n")  # student data: never committed
    context = multiprocessing.get_context("spawn")
    tasks, results = context.Queue(), context.Queue()
    for name in names:
        tasks.put(name)
    workers = [context.Process(target=_work, args=(k, settings, tasks, results), daemon=True)
               for k in range(min(jobs, len(names)))]
    for _ in workers:
        tasks.put(None)
    start = time.perf_counter()
    for w in workers:
        w.start()
    while len(run.results) < len(names):
        try:
            result = results.get(timeout=5)
        except queue.Empty:
            if not any(w.is_alive() for w in workers):
                done = {r.student for r in run.results}
                for name in names:
                    if name not in done:
                        run.results.append(StudentResult(name, False, 0.0, 0, -1, "a grading worker died"))
                break
            continue
        run.results.append(result)
        if logs is not None:
            (logs / f"{result.student}.log").write_text(result.log + ("\n" + result.error if result.error else ""))
        state = "graded" if result.success else "FAILED"
        retry = f", {result.attempts} attempts" if result.attempts > 1 else ""
        echo(f"[{len(run.results)}/{len(names)}] {result.student}: {state} in {result.seconds:.1f} s "
             f"(worker {result.worker}{retry})")
        if not result.success:
            echo("    " + (result.error.strip().splitlines() or ["(no error text)"])[-1])
    run.seconds = time.perf_counter() - start
    for w in workers:
        w.join(timeout=30)
    echo(run.summary())
    return run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m odolib.autograde.shard",
                                     description="Autograde an assignment with N parallel workers "
                                                 "(run in the course folder).")
    parser.add_argument("assignment")
    parser.add_argument("--jobs", "-j", type=int, default=2, help="parallel workers (default 2)")
    parser.add_argument("--shard", help="grade only share K of M of the class, e.g. 1/2 (several machines)")
    parser.add_argument("--student", action="append", help="grade only this student (repeatable)")
    parser.add_argument("--force", action="store_true", help="grade again students already autograded")
    parser.add_argument("--course", default=".", help="the course folder (default: here)")
    parser.add_argument("--unsandboxed", action="store_true",
                        help="grade without the sandbox where it is unavailable (students' code runs with your rights)")
    parser.add_argument("--logs", default="grading-logs", help="folder for each student's log (in the course)")
    parser.add_argument("--no-integrity", action="store_true", help="do not write the integrity report")
    args = parser.parse_args(argv)
    course = Path(args.course).resolve()
    run = grade(args.assignment, course, jobs=args.jobs, shard=parse_shard(args.shard), students=args.student,
                force=args.force, log_dir=course / args.logs / args.assignment, unsandboxed=args.unsandboxed)
    if not args.no_integrity:
        from .integrity import write_report

        paths = write_report(args.assignment, course)
        print(f"integrity report: {', '.join(str(p.relative_to(course)) for p in paths)}")
    return 1 if run.failed else 0


if __name__ == "__main__":
    sys.exit(main())
