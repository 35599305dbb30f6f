"""Wall time of sandboxed autograding with 1, 2, ... parallel workers (odolib.autograde.shard).

    python benchmarks/bench_sharded_grading.py                    # 20 submissions of m00, 1 and 2 workers
    python benchmarks/bench_sharded_grading.py -n 40 --jobs 1 2 4 --module m02_alignment

Builds a throw-away course from ``solutions/<module>`` (its own SQLite gradebook), submits N
copies of the solution (the release with every answer filled in from the source), and grades
them from scratch once per worker count, checking that every submission gets the same score.
The peer is nbgrader itself: 1 worker is nbgrader's one-after-the-other grading (plus the
sandbox). Wall times include starting the workers and waiting for the CPU when other processes
run. Run as root for the full sandbox (``make sandbox`` tells).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import nbformat

from odolib.autograde import shard
from odolib.autograde.sandbox import describe_status

REPO = Path(__file__).resolve().parents[1]


def _solved(release, source):
    """The release with every answer cell taken from the source, solution markers removed."""
    answers = {c.metadata["nbgrader"]["grade_id"]: c.source for c in source.cells
               if c.metadata.get("nbgrader", {}).get("solution")}
    nb = nbformat.from_dict(json.loads(json.dumps(release)))
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("solution") and meta.get("grade_id") in answers:
            cell.source = "\n".join(line for line in answers[meta["grade_id"]].split("\n")
                                    if "### BEGIN SOLUTION" not in line and "### END SOLUTION" not in line)
    return nb


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("-n", "--submissions", type=int, default=20)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--module", default="m00_foundations")
    args = parser.parse_args()
    nbgrader = str(Path(sys.executable).parent / "nbgrader")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    with tempfile.TemporaryDirectory(prefix="bench-grading-") as tmp:
        root = Path(tmp) / "course"
        shutil.copytree(REPO / "solutions" / args.module, root / "source" / args.module)
        (root / "nbgrader_config.py").write_text(
            "c = get_config()\n"
            f"load_subconfig({str(REPO / 'course' / 'nbgrader_config.py')!r})\n"
            f"c.CourseDirectory.root = {str(root)!r}\n"
            "c.CourseDirectory.source_directory = 'source'\n"
            "c.CourseDirectory.release_directory = 'release'\n"
            f"c.CourseDirectory.db_url = 'sqlite:///{root / 'gradebook.db'}'\n")
        subprocess.run([nbgrader, "generate_assignment", args.module, "--force"], cwd=root, env=env, check=True,
                       capture_output=True)
        names = sorted(p.name for p in (root / "source" / args.module).glob("*.ipynb"))
        notebooks = {n: _solved(nbformat.read(root / "release" / args.module / n, as_version=4),
                                nbformat.read(root / "source" / args.module / n, as_version=4)) for n in names}
        students = [f"student{i:03d}" for i in range(args.submissions)]
        for student in students:
            folder = root / "submitted" / student / args.module
            folder.mkdir(parents=True)
            for n, nb in notebooks.items():
                nbformat.write(nb, folder / n)
        from nbgrader.api import Gradebook

        print(f"{args.submissions} submissions of {args.module}; {describe_status()}")
        print(f"{'workers':>8} {'wall [s]':>9} {'per submission [s]':>19} {'speed-up':>9}")
        first = None
        for jobs in args.jobs:
            with Gradebook(f"sqlite:///{root / 'gradebook.db'}") as gb:
                for student in students:
                    try:
                        gb.remove_submission(args.module, student)
                    except Exception:
                        pass
            shutil.rmtree(root / "autograded", ignore_errors=True)
            start = time.perf_counter()
            run = shard.grade(args.module, root, jobs=jobs, echo=lambda line: None)
            wall = time.perf_counter() - start
            with Gradebook(f"sqlite:///{root / 'gradebook.db'}") as gb:
                scores = {gb.find_submission(args.module, s).score for s in students}
            first = first or wall
            note = "" if not run.failed and len(scores) == 1 else f"  (failed: {len(run.failed)}, scores {scores})"
            print(f"{jobs:>8} {wall:>9.1f} {wall / len(students):>19.2f} {first / wall:>9.2f}{note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
