"""A real browser for the tests: Debian's Chromium driven by Playwright for Python.

Playwright is used with the system Chromium (``executable_path``); no browser is downloaded.
Every launch gets a fresh profile, and every request that does not go to loopback is refused and
recorded, so a page that would need the network fails its test instead of touching it.

Without Chromium (or without the ``playwright`` package) the browser tests skip, saying how to
enable them -- except in CI (``CI=true``), where they fail: CI installs Chromium
(``environment/apt-packages.txt``) and must run them.
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import socket
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from .conftest import REPO

ARTIFACTS = REPO / "test-artifacts"
ENABLE = ("the browser tests need Debian's Chromium and the playwright Python package: "
          "as root `apt-get install -y chromium` (the package list is environment/apt-packages.txt), "
          "and `pip install -e '.[test]'` (make test does it)")
FLAGS = ["--headless", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage"]


def chromium_path() -> str | None:
    for candidate in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                      shutil.which("chromium-browser")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


def require_browser() -> str:
    """The Chromium executable; skips (fails in CI) when Chromium or playwright is missing."""
    missing = []
    path = chromium_path()
    if path is None:
        missing.append("no Chromium at /usr/bin/chromium")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package is not installed")
    if missing:
        message = f"BROWSER TESTS NOT RUN ({'; '.join(missing)}): {ENABLE}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return path


def _loopback(url: str) -> bool:
    parts = urlsplit(url)
    if parts.scheme in ("data", "blob", "about", "chrome", "chrome-extension"):
        return True
    host = (parts.hostname or "").lower()
    return host in ("localhost", "::1") or host.startswith("127.")


@dataclass
class Browser:
    context: object                              # playwright BrowserContext
    blocked: list[str] = field(default_factory=list)   # requests refused: not to loopback
    mirrored: list[str] = field(default_factory=list)  # requests answered from a local mirror


@contextmanager
def chromium(mirrors: dict[str, Path] | None = None):
    """A fresh headless Chromium (its own profile directory) with off-loopback requests refused.

    mirrors: URL prefix -> local folder; requests under a prefix are answered from the folder
    (a stand-in for a CDN the page loads from, e.g. Debian's MathJax for cdnjs' copy) and
    recorded in ``Browser.mirrored``; a missing file gets a 404."""
    executable = require_browser()
    from playwright.sync_api import sync_playwright

    args = FLAGS + (["--no-sandbox"] if os.geteuid() == 0 else [])
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile, sync_playwright() as p:
        # launch_persistent_context passes the fresh profile as --user-data-dir
        context = p.chromium.launch_persistent_context(
            profile, executable_path=executable, headless=True, args=args,
            viewport={"width": 1280, "height": 900})
        browser = Browser(context)

        def guard(route):
            url = route.request.url
            for prefix, folder in (mirrors or {}).items():
                if url.startswith(prefix):
                    path = Path(folder) / urlsplit(url[len(prefix):]).path.lstrip("/")
                    browser.mirrored.append(url)
                    if path.is_file():
                        kind = {".js": "application/javascript", ".css": "text/css", ".woff": "font/woff",
                                ".otf": "font/otf", ".eot": "application/vnd.ms-fontobject"}.get(path.suffix, "")
                        route.fulfill(status=200, body=path.read_bytes(), content_type=kind or None,
                                      headers={"Access-Control-Allow-Origin": "*"})
                    else:
                        route.fulfill(status=404, body=b"")
                    return
            if _loopback(url):
                route.continue_()
            else:
                browser.blocked.append(route.request.url)
                route.abort("blockedbyclient")

        context.route("**/*", guard)
        try:
            yield browser
        finally:
            context.close()


@contextmanager
def jupyter_server(command: list[str], cwd: Path, env: dict, port: int, token: str, probe: str = "/api/status",
                   seconds: float = 90.0):
    """Run a Jupyter server command (``make lab ...``, ``jupyter server ...``) in a process group
    of its own, wait until ``probe`` answers on the loopback port with the token, yield the base
    URL, and stop the whole group afterwards (SIGTERM, then SIGKILL)."""
    import signal
    import subprocess
    import time
    import urllib.request

    proc = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + seconds
        while True:
            try:
                req = urllib.request.Request(base + probe, headers={"Authorization": f"token {token}"})
                urllib.request.urlopen(req, timeout=5).close()
                break
            except OSError:
                if proc.poll() is not None:
                    raise AssertionError(f"{command[0]} exited early:\n{proc.stdout.read()[-3000:]}")
                if time.monotonic() > deadline:
                    raise AssertionError(f"the server did not answer {probe} within {seconds:.0f} s")
                time.sleep(0.5)
        yield base
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # keep the test output readable
        pass


@contextmanager
def static_server(folder: Path):
    """Serve ``folder`` on a free loopback port in a thread; yields the base URL."""
    handler = functools.partial(_QuietHandler, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


def artifact(name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS / name
