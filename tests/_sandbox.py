"""Helpers of the grading-safety tests: system tools they need, services they start.

A test that needs a missing tool skips with the command that installs it -- except in CI
(``CI=true``, root, apt available), where the tool must be there and the test fails instead.
Services (a TCP listener, a PostgreSQL server) run on loopback, started and stopped by the test.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import pytest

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
    from odolib.grading.sandbox import status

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
