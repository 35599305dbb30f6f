"""Autograde time per submission, this checkout next to another one (e.g. before a change).

    python benchmarks/bench_autograde.py                      # every module, this checkout
    python benchmarks/bench_autograde.py --other ../old       # and the checkout at ../old, alternating
    python benchmarks/bench_autograde.py -m m03_icp -n 3 --rounds 2

For each module a temporary course is made from a checkout's own ``solutions/`` and
``course/nbgrader_config.py`` (as tests/_nbgrader.py does), ``n`` solved submissions are
autograded with ``nbgrader autograde`` (sandboxed, one worker), and the wall time per submission
is printed; the course's grader cache (the held-back drives of m03, generated once per course
secret, as ``make autograde`` does before its workers start) is filled before the clock starts.
With ``--other``, the same is done for the other checkout with its own virtual
environment (``OTHER/.venv``, e.g. a copy of this one whose editable ``odolib`` points there), the
two alternating round by round so that the load of a shared machine falls on both alike; the
ratio (this / other) is printed per module.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MODULES = ("m00_foundations", "m01_proprioceptive", "m02_alignment", "m03_icp", "m04_visual_odometry", "m05_fusion")
SECRET = "odolib-benchmark-secret-0123456789abcdef0123456789"


def _solved(release: dict, source: dict) -> dict:
    answers = {c["metadata"].get("nbgrader", {}).get("grade_id"): c["source"] for c in source["cells"]
               if c["metadata"].get("nbgrader", {}).get("solution")}
    nb = json.loads(json.dumps(release))
    for cell in nb["cells"]:
        gid = cell["metadata"].get("nbgrader", {}).get("grade_id")
        if cell["metadata"].get("nbgrader", {}).get("solution") and gid in answers:
            text = "".join(answers[gid]) if isinstance(answers[gid], list) else answers[gid]
            cell["source"] = "\n".join(line for line in text.split("\n")
                                       if "### BEGIN SOLUTION" not in line and "### END SOLUTION" not in line)
    return nb


def grade(repo: Path, module: str, n: int, work: Path) -> float:
    """Seconds per submission of ``nbgrader autograde`` on n solved submissions of ``module``."""
    root = work / "course"
    shutil.rmtree(work, ignore_errors=True)
    (root / "source").mkdir(parents=True)
    shutil.copytree(repo / "solutions" / module, root / "source" / module)
    (root / "nbgrader_config.py").write_text(
        "c = get_config()\n"
        f"load_subconfig({str(repo / 'course' / 'nbgrader_config.py')!r})\n"
        f"c.CourseDirectory.root = {str(root)!r}\n"
        "c.CourseDirectory.source_directory = 'source'\nc.CourseDirectory.release_directory = 'release'\n"
        f"c.CourseDirectory.db_url = 'sqlite:///{root / 'gradebook.db'}'\n"
        f"c.TrustedChecks.cache_dir = {str(HERE / '.grader-cache-tests')!r}\nc.TrustedChecks.variants = 2\n")
    (root / ".course-secret").write_text(SECRET + "\n")
    (root / ".course-secret").chmod(0o600)
    bin_dir = repo / ".venv" / "bin" if (repo / ".venv" / "bin" / "nbgrader").exists() else BIN
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
           "ODOLIB_DATA": str(HERE / ".odolib-data")}  # the same data for both (an older config may need it)

    def nbgrader(*args):
        proc = subprocess.run([str(bin_dir / "nbgrader"), *args], cwd=root, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"nbgrader {' '.join(args)}: {proc.stderr[-2000:]}")

    nbgrader("generate_assignment", module, "--force")
    for i in range(n):
        folder = root / "submitted" / f"student{i}" / module
        folder.mkdir(parents=True)
        for path in sorted((root / "source" / module).glob("*.ipynb")):
            source = json.loads(path.read_text())
            release = json.loads((root / "release" / module / path.name).read_text())
            (folder / path.name).write_text(json.dumps(_solved(release, source)))
        (folder / "timestamp.txt").write_text("2026-01-01 12:00:00.000000 UTC")
    warm = repo / "odolib" / "autograde" / "warm.py"
    if warm.is_file() and "def warm_course" in warm.read_text():  # (an older checkout has none)
        subprocess.run([str(bin_dir / "python"), "-m", "odolib.autograde.warm", "--course", str(root),
                        module.split("_")[0]], cwd=root, env=env, capture_output=True, text=True, check=True)
    start = time.perf_counter()
    nbgrader("autograde", module)
    return (time.perf_counter() - start) / n


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-m", "--module", action="append", help="a module (default: all)")
    parser.add_argument("-n", type=int, default=2, help="solved submissions per run (default 2)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds (default 1)")
    parser.add_argument("--other", type=Path, help="another checkout to time next to this one")
    args = parser.parse_args(argv)
    repos = {"this": HERE} | ({"other": args.other.resolve()} if args.other else {})
    with tempfile.TemporaryDirectory(prefix="bench-autograde-") as tmp:
        for module in args.module or MODULES:
            times: dict[str, list[float]] = {name: [] for name in repos}
            for _ in range(args.rounds):
                for name, repo in repos.items():
                    times[name].append(grade(repo, module, args.n, Path(tmp) / name))
            line = "  ".join(f"{name} {statistics.median(t):6.1f} s" for name, t in times.items())
            if args.other:
                line += f"  ratio {statistics.median(times['this']) / statistics.median(times['other']):.2f}"
            print(f"{module:22s} per submission: {line}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
