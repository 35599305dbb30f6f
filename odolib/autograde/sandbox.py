"""The grading sandbox: what a student's kernel may see and use while nbgrader grades it.

Every submission's kernel is started through a command built here (see
:mod:`odolib.autograde.kernel` for the Jupyter side). The command stacks three maintained,
single-purpose tools of Debian (util-linux and bubblewrap), each doing one job:

``bwrap`` (bubblewrap, the sandbox of Flatpak)
    new mount, PID, network, IPC and UTS namespaces. The kernel sees an empty root file system
    into which only these are mounted, read-only: the system (``/usr`` and a few files of
    ``/etc``), the Python environment (interpreter, venv, the source folders of editable
    installs such as ``odolib``) and the course's data cache. Its working directory is a fresh
    size-limited ``tmpfs`` at the submission's path holding read-only views of the assignment's
    files (not the notebook, whose restored hidden tests stay with the grader). ``/tmp`` and
    ``/dev/shm`` are private size-limited ``tmpfs``. Nothing else exists: not the gradebook,
    not ``solutions/``, not the other students' folders, not the grader's home or sockets. The
    private network namespace has only its own loopback device, so no connection reaches the
    grader's ports or any other host; the kernel talks to the grader over Unix sockets (ZeroMQ
    IPC) in its runtime folder, the one writable folder it shares with the grader. A private
    PID namespace hides the grader's processes (and their environment); when the grader stops
    the kernel, every process the kernel forked dies with it. ``--die-with-parent`` kills the
    sandbox if the grader dies.
``setpriv`` (util-linux)
    switches to an unprivileged user that owns nothing (one per concurrent kernel, so the
    process limit of one student cannot starve another), clears supplementary groups, drops
    every capability and sets ``no_new_privs`` (no set-uid escalation). Only when the grader
    runs as root; otherwise bubblewrap's user namespace keeps the grader's own user id, and the
    mounts above are what protect the files.
``prlimit`` (util-linux)
    kernel resource limits of the process and everything it starts: address space (memory),
    CPU seconds, size of a written file, open files, number of processes and threads, no core
    dumps.

The environment is replaced, not inherited: the kernel gets ``PATH``, ``HOME`` and the few
variables listed in :func:`kernel_environment`, never the grader's (which may hold a database
password in ``NBGRADER_DB_URL``).

This module only builds commands and checks that they can run; it imports nothing of Jupyter.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import importlib.metadata
import importlib.util
import json
import os
import pwd
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

__all__ = ["Limits", "SandboxStatus", "Slot", "status", "python_paths", "data_dir", "kernel_environment",
           "bwrap_command", "acquire_slot", "claim_slot", "UNSANDBOXED_ENV", "USER_PREFIX"]

#: Set to 1 to grade without the sandbox where it is unavailable (an explicit, logged choice).
UNSANDBOXED_ENV = "ODOLIB_UNSANDBOXED"
#: The unprivileged users the kernels run as when the grader is root: odolib-grader0, 1, ...
USER_PREFIX = "odolib-grader"
MAX_SLOTS = 64

GiB = 1024 ** 3
MiB = 1024 ** 2


@dataclass(frozen=True)
class Limits:
    """Resource limits of one grading kernel (and every process it starts).

    memory: address-space limit of each process [bytes] (RLIMIT_AS: an allocation beyond it
        raises MemoryError in Python instead of pushing the machine into swap or the OOM killer).
    cpu_seconds: CPU time of each process [s] (RLIMIT_CPU: the kernel is killed when it is used
        up; the per-cell wall-clock timeout of nbgrader handles sleeping or blocked code).
    file_size: largest file a process may write [bytes] (RLIMIT_FSIZE: writes beyond it fail).
    open_files: open file descriptors per process (RLIMIT_NOFILE).
    processes: processes and threads of the kernel's user (RLIMIT_NPROC: a fork bomb stops here).
    workdir_size, tmp_size, shm_size: sizes of the kernel's writable tmpfs file systems
        (working directory, /tmp, /dev/shm) [bytes]; they bound the disk a submission can fill.
    data_size: room for data sequences generated in the sandbox when the course's data cache
        lacks them [bytes] (kept in a private tmpfs, discarded afterwards).
    threads: BLAS/OpenMP threads of the kernel (1: graders run several kernels side by side).
    """

    memory: int = 4 * GiB
    cpu_seconds: int = 1200
    file_size: int = 256 * MiB
    open_files: int = 512
    processes: int = 256
    workdir_size: int = 512 * MiB
    tmp_size: int = 256 * MiB
    shm_size: int = 64 * MiB
    data_size: int = 2 * GiB
    threads: int = 1

    #: environment variables that override each field (e.g. ODOLIB_GRADING_MEMORY=2G)
    ENV = {"memory": "ODOLIB_GRADING_MEMORY", "cpu_seconds": "ODOLIB_GRADING_CPU",
           "file_size": "ODOLIB_GRADING_FILE_SIZE", "open_files": "ODOLIB_GRADING_OPEN_FILES",
           "processes": "ODOLIB_GRADING_PROCESSES", "workdir_size": "ODOLIB_GRADING_WORKDIR_SIZE",
           "tmp_size": "ODOLIB_GRADING_TMP_SIZE", "data_size": "ODOLIB_GRADING_DATA_SIZE",
           "threads": "ODOLIB_GRADING_THREADS"}

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> "Limits":
        """The defaults, overridden by the ``ODOLIB_GRADING_*`` variables of ``environ``
        (sizes accept the suffixes K, M, G)."""
        environ = os.environ if environ is None else environ
        values = {}
        for name, var in cls.ENV.items():
            if environ.get(var):
                values[name] = parse_size(environ[var], var)
        return replace(cls(), **values)

    def prlimit_args(self) -> list[str]:
        """Arguments of ``prlimit`` (soft = hard: the kernel cannot raise them again)."""
        pairs = [("as", self.memory), ("cpu", self.cpu_seconds), ("fsize", self.file_size),
                 ("nofile", self.open_files), ("nproc", self.processes), ("core", 0)]
        return [f"--{name}={value}:{value}" for name, value in pairs]

    def describe(self) -> str:
        return (f"memory {self.memory / GiB:g} GiB, CPU {self.cpu_seconds} s, file size "
                f"{self.file_size / MiB:g} MiB, {self.open_files} open files, {self.processes} "
                f"processes/threads, working directory {self.workdir_size / MiB:g} MiB")


def parse_size(text: str, name: str = "size") -> int:
    """``"2G"`` -> 2147483648; plain integers are returned as they are."""
    text = text.strip()
    factor = {"K": 1024, "M": MiB, "G": GiB}.get(text[-1:].upper(), 1)
    number = text[:-1] if factor != 1 else text
    try:
        value = int(float(number) * factor)
    except ValueError:
        raise ValueError(f"{name}: expected a number with an optional K/M/G suffix, got {text!r}") from None
    if value < 0:
        raise ValueError(f"{name}: must not be negative, got {text!r}")
    return value


# ------------------------------------------------------------------------------------ status

@dataclass(frozen=True)
class SandboxStatus:
    """Whether kernels can be sandboxed here, and how.

    available: the sandbox command ran a test program successfully.
    mode: ``"root"`` (separate unprivileged users; the grader runs as root), ``"userns"``
        (the grader's own user id inside a user namespace) or ``None``.
    reason: a sentence for the instructor (what is missing and how to get it).
    """

    available: bool
    mode: str | None
    reason: str


@functools.lru_cache(maxsize=1)
def status() -> SandboxStatus:
    """Probe the sandbox once per process: run ``true`` through the full sandbox command."""
    if not sys.platform.startswith("linux"):
        return SandboxStatus(False, None, f"the grading sandbox needs Linux (bubblewrap); this is {sys.platform}")
    missing = [tool for tool in ("bwrap", "setpriv", "prlimit") if shutil.which(tool) is None]
    if missing:
        return SandboxStatus(False, None, f"{', '.join(missing)} not found: install them with "
                                          "`apt-get install bubblewrap util-linux` (Debian/Ubuntu)")
    mode = "root" if os.geteuid() == 0 else "userns"
    with tempfile.TemporaryDirectory(prefix="odolib-probe-") as tmp:
        try:
            with acquire_slot(mode) as slot:
                env = kernel_environment(Path(tmp), Limits())
                cmd = bwrap_command(["/bin/true"], cwd=Path(tmp), runtime=Path(tmp), files=[],
                                    limits=Limits(), slot=slot, env=env, readable=[])
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)
        except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
            return SandboxStatus(False, None, f"the sandbox could not start: {exc}")
    if proc.returncode != 0:
        hint = ("unprivileged user namespaces are disabled or restricted (sysctl "
                "kernel.unprivileged_userns_clone, or AppArmor's restrict_unprivileged_userns); run "
                "the grader as root, or allow them" if mode == "userns" else
                "the machine does not allow new namespaces (a container without CAP_SYS_ADMIN?)")
        return SandboxStatus(False, None, f"bubblewrap failed ({proc.stderr.strip()[-300:]}): {hint}")
    if mode == "root":
        return SandboxStatus(True, mode, "sandbox: bubblewrap namespaces, a separate unprivileged "
                                         f"user per kernel ({USER_PREFIX}N), resource limits")
    return SandboxStatus(True, mode, "sandbox: bubblewrap user namespace with the grader's own user id "
                                     "(run as root for separate users), resource limits")


# ------------------------------------------------------------------------------- user slots

@dataclass
class Slot:
    """A kernel's user: ``uid``/``gid`` (None in user-namespace mode), held through an exclusive
    lock on a file so that two concurrent kernels of this machine never share it."""

    index: int
    uid: int | None
    gid: int | None
    handle: object = field(default=None, repr=False)

    def release(self) -> None:
        """Free the slot: first every process left of its user is killed and waited for, so
        the next kernel of this slot starts with no process counted against its limit."""
        if self.handle is None:
            return
        if self.uid is not None:
            kill_user_processes(self.uid)
        self.handle.close()  # closing the file releases the lock
        self.handle = None


def _processes_of(uid: int) -> list[int]:
    pids = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/status") as f:
                fields = dict(line.split(":", 1) for line in f if ":" in line)
            if int(fields["Uid"].split()[0]) == uid and not fields["State"].strip().startswith("Z"):
                pids.append(int(entry.name))  # (a zombie is gone already; its parent reaps it)
        except (OSError, ValueError, KeyError):
            continue
    return pids


def kill_user_processes(uid: int, timeout: float = 10.0) -> int:
    """SIGKILL every process whose real user is ``uid`` (a grading user owns nothing else) and
    wait until they are gone; returns how many there were."""
    if uid == 0:
        raise ValueError("uid: refusing to kill the processes of root")
    deadline = time.monotonic() + timeout
    found = 0
    while True:
        pids = _processes_of(uid)
        if not pids or time.monotonic() > deadline:
            return found
        found = max(found, len(pids))
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)


def _lock_dir() -> Path:
    base = Path("/run") if os.geteuid() == 0 and os.access("/run", os.W_OK) else Path(tempfile.gettempdir())
    path = base / f"odolib-grading-{os.geteuid()}"
    path.mkdir(mode=0o700, exist_ok=True)
    return path


def _grader_user(index: int) -> tuple[int, int]:
    """uid and gid of ``odolib-grader<index>``, created (system user, no home, no login shell)
    if missing. Needs root."""
    name = f"{USER_PREFIX}{index}"
    try:
        entry = pwd.getpwnam(name)
    except KeyError:
        useradd = shutil.which("useradd") or "/usr/sbin/useradd"
        proc = subprocess.run([useradd, "--system", "--no-create-home", "--home-dir", "/nonexistent",
                               "--shell", "/usr/sbin/nologin", "--user-group",
                               "--comment", "odolib grading kernel", name],
                              capture_output=True, text=True)
        try:
            entry = pwd.getpwnam(name)
        except KeyError:
            raise RuntimeError(f"could not create the grading user {name}: {proc.stderr.strip()}") from None
    return entry.pw_uid, entry.pw_gid


def claim_slot(mode: str) -> Slot:
    """Lock the first free slot; the caller releases it with ``Slot.release()``."""
    folder = _lock_dir()
    for index in range(MAX_SLOTS):
        handle = open(folder / f"slot-{index}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            uid, gid = _grader_user(index) if mode == "root" else (None, None)
        except BaseException:
            handle.close()
            raise
        return Slot(index, uid, gid, handle)
    raise RuntimeError(f"all {MAX_SLOTS} grading slots of this machine are in use")


@contextlib.contextmanager
def acquire_slot(mode: str):
    """:func:`claim_slot` for the duration of a block."""
    slot = claim_slot(mode)
    try:
        yield slot
    finally:
        slot.release()


# ---------------------------------------------------------------------- what the kernel sees

def _editable_roots() -> list[Path]:
    """Package folders of editable installs (``pip install -e``), which live outside the
    environment: only the package folders, never the project root that holds them (the
    course repository also holds solutions/ and the gradebook)."""
    roots: list[Path] = []
    for dist in importlib.metadata.distributions():
        try:
            direct = dist.read_text("direct_url.json")
        except Exception:
            continue
        if not direct or '"editable": true' not in direct.replace("'", '"'):
            continue
        names = (dist.read_text("top_level.txt") or "").split()
        if not names:
            names = [dist.metadata["Name"].replace("-", "_")]
        for name in names:
            spec = importlib.util.find_spec(name)
            if spec is None:
                continue
            for location in (spec.submodule_search_locations or []):
                roots.append(Path(location))
            if spec.origin and not spec.submodule_search_locations:
                roots.append(Path(spec.origin))
    return roots


@functools.lru_cache(maxsize=1)
def python_paths() -> tuple[Path, ...]:
    """What the kernel needs of the Python installation: the environment, its base interpreter
    and the folders of editable installs (real paths, without duplicates or nested entries)."""
    candidates = [Path(sys.prefix), Path(sys.base_prefix), Path(sys.exec_prefix), Path(sys.base_exec_prefix),
                  Path(sysconfig.get_paths()["stdlib"]), Path(sysconfig.get_paths()["platstdlib"]),
                  Path(os.path.realpath(sys.executable)).parent.parent, *_editable_roots()]
    # os.path.exists: a folder this user may not even look at (an interpreter under another
    # user's home) is left out, not an error -- the sandbox could not mount it anyway
    real = sorted({Path(os.path.realpath(p)) for p in candidates if os.path.exists(p)}, key=lambda p: len(p.parts))
    keep: list[Path] = []
    for path in real:
        if path == Path("/") or any(parent in keep for parent in path.parents):
            continue
        if path.parts[1:2] == ("usr",):  # /usr is mounted anyway
            continue
        keep.append(path)
    return tuple(keep)


def data_dir() -> Path | None:
    """The course's data cache (``$ODOLIB_DATA``), if it is set."""
    value = os.environ.get("ODOLIB_DATA")
    return Path(os.path.realpath(value)) if value else None


def _matplotlib_cache() -> Path | None:
    """The grader's matplotlib cache (its font list saves every kernel a font scan)."""
    for candidate in (os.environ.get("MPLCONFIGDIR"), str(Path.home() / ".cache" / "matplotlib")):
        if candidate and list(Path(candidate).glob("fontlist-*.json")):
            return Path(candidate)
    return None


KERNEL_HOME = "/tmp/home"
MPL_DIR = "/tmp/matplotlib"


def kernel_environment(cwd: Path, limits: Limits, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The kernel's whole environment (nothing of the grader's leaks into it)."""
    env = {
        "PATH": os.pathsep.join([str(Path(sys.executable).parent), "/usr/local/bin", "/usr/bin", "/bin"]),
        "HOME": KERNEL_HOME,
        "USER": "student", "LOGNAME": "student",
        "LANG": os.environ.get("LANG", "C.UTF-8"),
        "TMPDIR": "/tmp",
        # the inline backend: a submission's plots become images of the autograded notebook (shown to you)
        "MPLBACKEND": "module://matplotlib_inline.backend_inline",
        "MPLCONFIGDIR": MPL_DIR,
        "IPYTHONDIR": f"{KERNEL_HOME}/.ipython",
        "JUPYTER_CONFIG_DIR": f"{KERNEL_HOME}/.jupyter",
        "JUPYTER_DATA_DIR": f"{KERNEL_HOME}/.local/share/jupyter",
        "JUPYTER_RUNTIME_DIR": f"{KERNEL_HOME}/.local/share/jupyter/runtime",
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTHONNOUSERSITE": "1",
        "PYDEVD_DISABLE_FILE_VALIDATION": "1",
        "MALLOC_ARENA_MAX": "2",
        "NBGRADER_EXECUTION": os.environ.get("NBGRADER_EXECUTION", "autograde"),
        # ipykernel watches the process named here and quits when it goes; inside the PID
        # namespace the grader is invisible, and 1 tells ipykernel not to watch (bubblewrap's
        # --die-with-parent does that job)
        "JPY_PARENT_PID": "1",
    }
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        env[var] = str(limits.threads)
    data = data_dir()
    if data is not None:
        env["ODOLIB_DATA"] = str(data)
    for var in ("ODOLIB_COURSE_ID", "TZ"):
        if var in os.environ:
            env[var] = os.environ[var]
    env.update(extra or {})
    return env


def _ancestors_dirs(path: Path, made: set[Path]) -> list[str]:
    """``--dir`` for every missing ancestor (mode 0755: bubblewrap would create them 0700, and
    the kernel's user could not pass through them)."""
    out: list[str] = []
    for parent in reversed(path.parents):
        if parent == Path("/") or parent in made:
            continue
        made.add(parent)
        out += ["--perms", "0755", "--dir", str(parent)]
    return out


def _system_args(made: set[Path]) -> list[str]:
    args = ["--ro-bind", "/usr", "/usr"]
    made.add(Path("/usr"))
    for top in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        host = Path("/") / top
        if host.is_symlink():
            args += ["--symlink", os.readlink(host), str(host)]
        elif host.is_dir():
            args += ["--ro-bind", str(host), str(host)]
    made.add(Path("/etc"))
    args += ["--perms", "0755", "--dir", "/etc"]
    for name in ("ld.so.cache", "ld.so.conf", "ld.so.conf.d", "localtime", "timezone", "nsswitch.conf",
                 "passwd", "group", "hosts", "mime.types", "fonts", "alternatives", "ssl/certs",
                 "matplotlibrc", "xdg", "os-release"):
        host = Path("/etc") / name
        if host.exists():
            args += _ancestors_dirs(host, made) + ["--ro-bind", str(host), str(host)]
    return args


def bwrap_command(kernel_argv: list[str], *, cwd: Path, runtime: Path, files: list[Path], limits: Limits,
                  slot: Slot, env: dict[str, str], readable: list[Path] | None = None,
                  read_only_in_runtime: list[Path] = ()) -> list[str]:
    """The full command that runs ``kernel_argv`` in the sandbox.

    kernel_argv: the kernel's own command (e.g. ``python -m ipykernel_launcher -f FILE``).
    cwd: the kernel's working directory (a fresh tmpfs is mounted there, same path inside).
    runtime: the folder shared with the grader (connection file, IPC sockets), writable.
    files: files and folders to show read-only inside ``cwd`` (the assignment's files).
    limits: resource limits. slot: the user to run as (see :func:`acquire_slot`).
    env: the kernel's whole environment (see :func:`kernel_environment`); nothing else is passed.
    readable: extra read-only paths; default: :func:`python_paths`, the data cache, the
        matplotlib font cache.
    read_only_in_runtime: folders inside ``runtime`` mounted read-only over themselves (the
        grader's requests: the kernel can read them, neither change nor replace them).
    """
    cwd, runtime = Path(cwd), Path(runtime)
    if readable is None:
        readable = list(python_paths())
    made: set[Path] = set()
    ns = (["--unshare-ipc", "--unshare-pid", "--unshare-net", "--unshare-uts", "--unshare-cgroup-try"]
          if slot.uid is not None else ["--unshare-all", "--unshare-user"])
    args = ["bwrap", *ns, "--die-with-parent", "--hostname", "grading", *_system_args(made),
            "--proc", "/proc", "--dev", "/dev",
            "--perms", "1777", "--size", str(limits.shm_size), "--tmpfs", "/dev/shm",
            "--perms", "1777", "--size", str(limits.tmp_size), "--tmpfs", "/tmp",
            "--perms", "1777", "--dir", KERNEL_HOME]
    made |= {Path("/proc"), Path("/dev"), Path("/tmp"), Path(KERNEL_HOME)}
    for path in readable:
        path = Path(path)
        if path.exists():
            args += _ancestors_dirs(path, made) + ["--ro-bind", str(path), str(path)]
            made.add(path)
    mpl = _matplotlib_cache() if readable else None
    if mpl is not None:
        args += ["--perms", "1777", "--dir", MPL_DIR]
        for font_list in sorted(mpl.glob("fontlist-*.json")):
            args += ["--ro-bind", str(font_list), f"{MPL_DIR}/{font_list.name}"]
    data = data_dir() if readable else None
    if data is not None:
        # the cache read-only, in a private tmpfs where missing sequences can still be generated
        args += _ancestors_dirs(data, made) + ["--perms", "1777", "--size", str(limits.data_size),
                                               "--tmpfs", str(data)]
        made.add(data)
        if data.is_dir():
            for entry in sorted(data.iterdir()):
                args += ["--ro-bind", str(entry), str(entry)]
    args += _ancestors_dirs(runtime, made) + ["--bind", str(runtime), str(runtime)]
    made.add(runtime)
    for folder in read_only_in_runtime:
        args += ["--ro-bind", str(folder), str(folder)]
    if cwd != runtime:
        args += _ancestors_dirs(cwd, made) + ["--perms", "1777", "--size", str(limits.workdir_size),
                                              "--tmpfs", str(cwd)]
        for entry in files:
            entry = Path(entry)
            args += ["--ro-bind", str(entry), str(cwd / entry.name)]
    # the root itself (a tmpfs of bwrap's, holding the folders made above) read-only: in the
    # user-namespace mode the kernel would own it, and could fill memory through it
    args += ["--remount-ro", "/", "--chdir", str(cwd), "--clearenv"]
    for name, value in sorted(env.items()):
        args += ["--setenv", name, value]
    args += ["--"]
    if slot.uid is not None:
        args += ["setpriv", f"--reuid={slot.uid}", f"--regid={slot.gid}", "--clear-groups",
                 "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs"]
    args += ["prlimit", *limits.prlimit_args(), "--", *kernel_argv]
    return args


def describe_status() -> str:
    """One line for logs and the command line."""
    st = status()
    return st.reason if st.available else f"NO SANDBOX: {st.reason}"


def unsandboxed_allowed() -> bool:
    return os.environ.get(UNSANDBOXED_ENV, "").strip().lower() in ("1", "true", "yes")


def main(argv: list[str] | None = None) -> int:
    """``python -m odolib.autograde.sandbox [--check | --setup N]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m odolib.autograde.sandbox",
                                     description="Check (or prepare) the sandbox of grading kernels.")
    parser.add_argument("--setup", type=int, metavar="N", default=0,
                        help="create the unprivileged users of N concurrent kernels (needs root)")
    parser.add_argument("--json", action="store_true", help="print the status as JSON")
    args = parser.parse_args(argv)
    if args.setup:
        if os.geteuid() != 0:
            print("--setup needs root: the kernels run as separate users only when the grader is root")
            return 2
        for index in range(args.setup):
            uid, gid = _grader_user(index)
            print(f"{USER_PREFIX}{index}: uid {uid}, gid {gid}")
    st = status()
    if args.json:
        print(json.dumps({"available": st.available, "mode": st.mode, "reason": st.reason,
                          "limits": Limits.from_env().describe()}))
    else:
        print(describe_status())
        if st.available:
            print(f"limits: {Limits.from_env().describe()}")
    return 0 if st.available else 1


if __name__ == "__main__":
    raise SystemExit(main())
