"""A Jupyter kernel manager that starts each kernel inside the grading sandbox.

nbgrader's autograde executes a notebook with nbclient, which asks a kernel manager to start
the kernel of the notebook's kernelspec. :class:`SandboxKernelManager` is that manager with
these changes:

* the kernelspec's command is wrapped by :func:`odolib.autograde.sandbox.bwrap_command`
  (namespaces, unprivileged user, resource limits, read-only environment);
* the kernel's channels use ZeroMQ's IPC transport (Unix sockets) in a private runtime folder,
  the only folder the kernel shares with the grader: the sandbox has a network namespace of
  its own, so TCP on the grader's loopback could not reach it, and no port is opened;
* interrupts are sent as ``interrupt_request`` messages on the control channel (the signal
  of the default mode would reach the sandbox's outer process, not the kernel);
* the kernel starts through :mod:`odolib.grading.boot`, which imports the checker before any
  cell runs, and gets the request and result folders of verified test cells
  (:mod:`odolib.autograde.trusted`): ``inbox`` read-only, ``outbox`` its own.

Each manager holds one user slot (see :func:`odolib.autograde.sandbox.claim_slot`) from the
kernel's start to its cleanup, so concurrent kernels never share a user id.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from jupyter_client.manager import AsyncKernelManager
from traitlets import CaselessStrEnum

from .sandbox import Limits, Slot, bwrap_command, claim_slot, kernel_environment, status

__all__ = ["SandboxKernelManager", "SandboxUnavailable", "visible_files"]


class SandboxUnavailable(RuntimeError):
    """The sandbox cannot be set up on this machine (the message says why and what to do)."""


def visible_files(cwd: Path) -> list[Path]:
    """What the kernel sees of its working directory: every entry except the notebooks (the
    graded notebook there holds the restored hidden tests), checkpoints, and symbolic links."""
    out = []
    for entry in sorted(Path(cwd).iterdir()):
        if entry.is_symlink() or entry.name == ".ipynb_checkpoints" or entry.suffix == ".ipynb":
            continue
        out.append(entry)
    return out


def boot_command(argv: list[str]) -> list[str]:
    """The kernel's command with ``-m ipykernel_launcher`` replaced by ``-m odolib.grading.boot``
    (the checker is imported before any cell runs); any other command stays as it is."""
    argv = list(argv)
    for i in range(len(argv) - 1):
        if argv[i] == "-m" and argv[i + 1] == "ipykernel_launcher":
            argv[i + 1] = "odolib.grading.boot"
            break
    return argv


def _short_tmp() -> str:
    """A folder for runtime directories whose paths stay short (Unix socket paths are limited
    to about 100 characters)."""
    base = tempfile.gettempdir()
    return base if len(base) < 40 else "/tmp"


class SandboxKernelManager(AsyncKernelManager):
    """AsyncKernelManager whose kernels run in the grading sandbox (see module docstring)."""

    transport = CaselessStrEnum(["tcp", "ipc"], default_value="ipc", config=True,
                                help="ZeroMQ transport; ipc (Unix sockets) for sandboxed kernels")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.limits: Limits = Limits.from_env()
        self._runtime: Path | None = None
        self._slot: Slot | None = None
        self._stderr = None

    @property
    def exit_status(self) -> int | None:
        """Exit status of the sandbox process once it has ended (negative: killed by a signal)."""
        process = getattr(self.provisioner, "process", None)
        return None if process is None else process.poll()

    def _prepare_runtime(self, mode: str) -> None:
        if self._runtime is not None:
            return  # a restart keeps the runtime folder and the user
        self._slot = claim_slot(mode)
        try:
            self._runtime = Path(tempfile.mkdtemp(prefix="odk-", dir=_short_tmp()))
            if self._slot.uid is not None:
                os.chown(self._runtime, self._slot.uid, self._slot.gid)
        except BaseException:
            self._release()
            raise
        self.connection_file = str(self._runtime / "kernel.json")
        self.ip = str(self._runtime / "kernel")  # IPC endpoints: kernel-1, kernel-2, ...
        # the grader's requests (read-only inside) and the kernel's results (odolib.autograde.trusted)
        for box in ("inbox", "outbox"):
            (self._runtime / box).mkdir()
            os.chmod(self._runtime / box, 0o755)
        if self._slot.uid is not None:
            os.chown(self._runtime / "outbox", self._slot.uid, self._slot.gid)

    @property
    def exchange(self):
        """The request and result folders of trusted checks (see odolib.autograde.trusted)."""
        from .trusted import Exchange
        if self._runtime is None:
            return None
        if getattr(self, "_exchange", None) is None or self._exchange.inbox.parent != self._runtime:
            self._exchange = Exchange(self._runtime / "inbox", self._runtime / "outbox")
        return self._exchange

    async def _async_pre_start_kernel(self, **kw):
        st = status()
        if not st.available:
            raise SandboxUnavailable(f"cannot sandbox the grading kernel: {st.reason}. To grade without "
                                     "a sandbox anyway, set ODOLIB_UNSANDBOXED=1 (make autograde "
                                     "UNSANDBOXED=1).")
        self._prepare_runtime(st.mode)
        assert self._runtime is not None and self._slot is not None
        requested = kw.get("cwd")
        cwd = Path(os.path.realpath(requested)) if requested else self._runtime / "work"
        cwd.mkdir(exist_ok=True)
        session = (kw.get("env") or {}).get("JPY_SESSION_NAME")
        kw["env"] = kernel_environment(cwd, self.limits, {"JPY_SESSION_NAME": session} if session else None)
        kernel_cmd, kw = await super()._async_pre_start_kernel(**kw)
        kernel_cmd = boot_command(kernel_cmd)
        if self._slot.uid is not None:  # the kernel's user must read the key of its channels
            os.chown(self.connection_file, self._slot.uid, self._slot.gid)
        self.kernel_spec.interrupt_mode = "message"
        files = [] if cwd == self._runtime / "work" else visible_files(cwd)
        cmd = bwrap_command(kernel_cmd, cwd=cwd, runtime=self._runtime, files=files, limits=self.limits,
                            slot=self._slot, env=kw["env"], read_only_in_runtime=[self._runtime / "inbox"])
        kw["cwd"] = str(self._runtime)  # where the sandbox process itself starts, on the host
        # the kernel's own stdout/stderr never reach the grader's terminal or log (a student could
        # flood them or print fake log lines); stderr is kept in the runtime folder for diagnosis
        kw["stdout"] = subprocess.DEVNULL
        if self._stderr is None:
            self._stderr = open(self._runtime / "kernel-stderr.log", "ab")
        kw["stderr"] = self._stderr
        self.log.debug("sandboxed kernel command: %s", cmd)
        return cmd, kw

    async def _async_cleanup_resources(self, restart: bool = False) -> None:
        try:
            await super()._async_cleanup_resources(restart=restart)
        finally:
            if not restart:
                self._release()

    def _release(self) -> None:
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        if self._runtime is not None:
            shutil.rmtree(self._runtime, ignore_errors=True)
            self._runtime = None
        if self._slot is not None:
            self._slot.release()
            self._slot = None

    def __del__(self):  # a manager dropped without cleanup must not keep its user slot
        try:
            self._release()
        except Exception:
            pass
