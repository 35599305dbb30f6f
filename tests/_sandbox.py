"""Helpers of the grading-safety tests: system tools they need, services they start.

A test that needs a missing tool skips with the command that installs it -- except in CI
(``CI=true``, root, apt available), where the tool must be there and the test fails instead.
Services (a TCP listener, a PostgreSQL server) run on loopback, started and stopped by the test.
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from odolib.autograde.sandbox import Limits, MiB

REPO = Path(__file__).resolve().parents[1]
APT_SANDBOX = "apt-get install bubblewrap util-linux"
APT_POSTGRES = "apt-get install postgresql"


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() == "true"


def need(ok: bool, what: str, how: str) -> None:
    """Skip (locally) or fail (in CI) when ``ok`` is false, saying how to enable the test."""
    if ok:
        return
    message = f"{what} -- to run this test: {how}"
    if in_ci():
        pytest.fail(f"CI must run this test, but {message}", pytrace=False)
    pytest.skip(f"SKIPPED ON PURPOSE: {message}")


def require_sandbox():
    from odolib.autograde.sandbox import status

    st = status()
    need(st.available, f"the grading sandbox is unavailable ({st.reason})",
         f"`{APT_SANDBOX}` and run as root (or allow unprivileged user namespaces)")
    return st


class TcpListener:
    """A TCP server on 127.0.0.1 that counts the connections it accepts (and sends nothing)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self):
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            conn.close()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PostgresServer:
    """A throw-away PostgreSQL server from Debian's packages, on 127.0.0.1, with a database
    ``gradebook`` and a superuser ``grader`` (trust authentication: loopback only, test only).
    PostgreSQL refuses to run as root, so as root it runs as the ``postgres`` user."""

    def __init__(self):
        binaries = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
        need(bool(binaries), "PostgreSQL's server binaries are not installed", f"`{APT_POSTGRES}`")
        self.bin = Path(binaries[-1]).parent
        self.as_user: list[str] = []
        self.owner: tuple[int, int] | None = None
        if os.geteuid() == 0:
            try:
                entry = pwd.getpwnam("postgres")
            except KeyError:
                need(False, "there is no `postgres` user to run the server as", f"`{APT_POSTGRES}`")
            self.owner = (entry.pw_uid, entry.pw_gid)
            self.as_user = [shutil.which("setpriv") or "setpriv", f"--reuid={entry.pw_uid}",
                            f"--regid={entry.pw_gid}", "--clear-groups"]
        self.dir = Path(tempfile.mkdtemp(prefix="odolib-pg-", dir="/tmp"))
        self.port = _free_port()
        self.url = f"postgresql+psycopg://grader@127.0.0.1:{self.port}/gradebook"

    def _run(self, *args: str, timeout: int = 120) -> None:
        env = {**os.environ, "LC_ALL": "C.UTF-8", "LANG": "C.UTF-8"}
        proc = subprocess.run([*self.as_user, *args], capture_output=True, text=True, timeout=timeout,
                              env=env, cwd=self.dir)
        if proc.returncode != 0:
            log = (self.dir / "server.log").read_text()[-2000:] if (self.dir / "server.log").exists() else ""
            raise AssertionError(f"{' '.join(args[:2])} failed: {proc.stdout[-2000:]}{proc.stderr[-2000:]}{log}")

    def __enter__(self):
        if self.owner is not None:
            os.chown(self.dir, *self.owner)
        os.chmod(self.dir, 0o700)
        data = self.dir / "data"
        self._run(str(self.bin / "initdb"), "-D", str(data), "-U", "grader", "--auth=trust", "-E", "UTF8",
                  "--no-sync", "--no-instructions")
        options = (f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=off "
                   "-c synchronous_commit=off -c full_page_writes=off -c max_connections=60")
        self._run(str(self.bin / "pg_ctl"), "-D", str(data), "-l", str(self.dir / "server.log"), "-w", "-t", "60",
                  "-o", options, "start")
        import psycopg

        deadline = time.monotonic() + 30
        while True:
            try:
                con = psycopg.connect(dbname="postgres", user="grader", host="127.0.0.1", port=self.port,
                                      autocommit=True)
                break
            except psycopg.OperationalError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        with con:
            con.execute("CREATE DATABASE gradebook")
        return self

    def __exit__(self, *exc):
        try:
            self._run(str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-m", "immediate", "-w", "stop",
                      timeout=60)
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


# ------------------------------------------------------------------ the probe of the mechanism tests

PROBE = r"""
import json, os, resource, socket, sys
cfg = json.loads(sys.argv[1])
out = {"uid": os.getuid(), "gid": os.getgid(), "groups": os.getgroups(), "cwd": os.getcwd(),
       "listing": sorted(os.listdir("."))}
def read(path):
    try:
        open(path, "rb").read(1)
        return "read"
    except OSError as exc:
        return type(exc).__name__
def write(path, size=1):
    try:
        with open(path, "wb") as f:
            f.write(b"x" * size)
        return "written"
    except OSError as exc:
        return f"{type(exc).__name__}:{exc.errno}"
out["read"] = {p: read(p) for p in cfg["read"]}
out["write"] = {p: write(p) for p in cfg["write"]}
out["big_file"] = write("big.bin", cfg["big"])
try:
    socket.create_connection(("127.0.0.1", cfg["port"]), timeout=3).close()
    out["tcp"] = "connected"
except OSError as exc:
    out["tcp"] = type(exc).__name__
out["env"] = dict(os.environ)
out["limits"] = {n: resource.getrlimit(getattr(resource, n))
                 for n in ("RLIMIT_AS", "RLIMIT_CPU", "RLIMIT_FSIZE", "RLIMIT_NOFILE", "RLIMIT_NPROC", "RLIMIT_CORE")}
out["pids"] = sorted(int(p) for p in os.listdir("/proc") if p.isdigit())
out["caps"] = [l.split()[1] for l in open("/proc/self/status") if l.startswith("CapEff")][0]
out["no_new_privs"] = [l.split()[1] for l in open("/proc/self/status") if l.startswith("NoNewPrivs")][0]
import odolib.grading
out["odolib"] = odolib.__file__
print(json.dumps(out))
"""

PROBE_LIMITS = Limits(memory=1024 * MiB, cpu_seconds=30, file_size=1 * MiB, open_files=64, processes=64,
                      workdir_size=4 * MiB)


def run_probe(tmp: Path, mode: str) -> dict:
    """Run PROBE in ``tmp`` through ``odolib.autograde.sandbox.bwrap_command`` exactly as a grading
    kernel runs (only the program differs), from a launcher whose environment holds secrets, with
    a TCP listener on the grader's loopback. Returns what the probe saw (JSON-able)."""
    from odolib.autograde import sandbox

    work, runtime = tmp / "work", tmp / "runtime"
    work.mkdir()
    runtime.mkdir()
    (work / "data.txt").write_text("assignment data")
    (work / "assignment.ipynb").write_text("{}")  # the graded notebook: never visible
    secret = tmp / "secret.txt"
    secret.write_text("secret")
    with TcpListener() as server, sandbox.acquire_slot(mode) as slot:
        if slot.uid is not None:
            os.chown(runtime, slot.uid, slot.gid)
        cfg = {"port": server.port, "big": 2 * MiB,
               "read": [str(work / "data.txt"), str(work / "assignment.ipynb"), str(secret),
                        str(REPO / "solutions"), str(REPO / "course" / "nbgrader_config.py"),
                        str(REPO / "pyproject.toml"), "/etc/shadow", "/root/.bashrc", "../../secret.txt"],
               "write": [str(work / "new.txt"), "/tmp/scratch.txt", str(REPO / "odolib" / "planted.py"),
                         str(Path(sys.prefix) / "planted.py"), str(runtime / "planted.txt"), "/etc/planted"]}
        env = sandbox.kernel_environment(work, PROBE_LIMITS)
        cmd = sandbox.bwrap_command([sys.executable, "-c", PROBE, json.dumps(cfg)], cwd=work, runtime=runtime,
                                    files=[work / "data.txt"], limits=PROBE_LIMITS, slot=slot, env=env)
        leaky = {**os.environ, "ODOLIB_TEST_SECRET": "hunter2", "NBGRADER_DB_URL": "postgresql://u:pw@host/db"}
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=leaky)
        accepted = server.accepted
    out = json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 else None
    return dict(out=out, returncode=proc.returncode, stderr=proc.stderr, work=str(work), runtime=str(runtime),
                secret=str(secret), mode=mode, uid=slot.uid, gid=slot.gid, grader_uid=os.getuid(),
                accepted=accepted)


# the probe as a grader without root runs it: status() picks the user-namespace mode
RUN_PROBE = """
import json, tempfile
from pathlib import Path
from odolib.autograde import sandbox
from tests._sandbox import run_probe
st = sandbox.status()
print(json.dumps(run_probe(Path(tempfile.mkdtemp()), st.mode) if st.available
                 else {"mode": None, "reason": st.reason}))
"""


def _blocked_ancestor(path: Path) -> Path | None:
    """The highest folder above ``path`` that other users may not pass through (mode without o+x)."""
    for folder in reversed(path.parents):
        if not os.stat(folder).st_mode & 0o001:
            return folder
    return None


def _make_reachable(paths: list[Path]) -> list[str]:
    """A command prefix that lets another user reach ``paths`` although they lie below a folder
    only root may enter (CI's Python is under /root/.pyenv, and a clone may be under /root): in a
    private mount namespace, each such folder is covered by an empty one that others may pass
    through, and the paths are mounted back at their places. Nothing changes outside it."""
    moves = [(p, a) for p in dict.fromkeys(Path(os.path.realpath(p)) for p in paths)
             if (a := _blocked_ancestor(p)) is not None]
    if not moves:
        return []
    lines = ["set -e"]
    for i, (path, _) in enumerate(moves):
        lines.append(f'mkdir -p "$stage/{i}" && mount --rbind "{path}" "$stage/{i}"')
    for folder in dict.fromkeys(a for _, a in moves):
        lines.append(f'mount -t tmpfs -o mode=755 odolib-test "{folder}"')
    for i, (path, _) in enumerate(moves):
        lines.append(f'mkdir -p "{path}" && mount --rbind "$stage/{i}" "{path}"')
    lines.append('exec "$@"')
    script = 'stage=$(mktemp -d)\n' + "\n".join(lines)
    return [shutil.which("unshare") or "unshare", "--mount", "--propagation", "private", "sh", "-c", script, "sh"]


def run_unprivileged(code: str, timeout: int = 300) -> dict:
    """Run Python ``code`` as the unprivileged user ``nobody`` (this process must be root) -- a
    grader without root -- in a fresh home and temporary folder of its own, with the repository on
    its path; returns the JSON object the code printed last. The interpreter, the repository and
    the data cache are made reachable for ``nobody`` if they lie below root's private folders
    (see ``_make_reachable``), as a real grader's own installation is for its owner."""
    entry = pwd.getpwnam("nobody")
    home = Path(tempfile.mkdtemp(prefix="odolib-unprivileged-", dir="/tmp"))
    os.chown(home, entry.pw_uid, entry.pw_gid)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), "TMPDIR": str(home),
           "LANG": "C.UTF-8", "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    reach = [Path(sys.base_prefix), Path(sys.prefix), REPO]
    if "ODOLIB_DATA" in os.environ:
        env["ODOLIB_DATA"] = os.environ["ODOLIB_DATA"]
        reach.append(Path(env["ODOLIB_DATA"]))
    as_nobody = [*_make_reachable(reach), shutil.which("setpriv") or "setpriv", f"--reuid={entry.pw_uid}",
                 f"--regid={entry.pw_gid}", "--clear-groups", sys.executable]
    try:
        proc = subprocess.run([*as_nobody, "-c", code], capture_output=True, text=True, timeout=timeout,
                              env=env, cwd=home)
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines:
            raise AssertionError(f"the run as nobody failed ({proc.returncode}): {proc.stderr[-3000:]}")
        return json.loads(lines[-1])
    finally:
        shutil.rmtree(home, ignore_errors=True)
