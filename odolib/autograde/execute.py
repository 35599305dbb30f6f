"""nbgrader's Execute preprocessor, hardened for untrusted submissions.

``GradingExecute`` replaces ``nbgrader.preprocessors.Execute`` in the course's autograde
pipeline (``course/nbgrader_config.py``). It runs the notebook as nbgrader does (same kernel,
cell by cell, errors allowed, per-cell timeout), with these additions:

0. **Test cells verified by the grader.** A test cell of ``check(...)`` calls is not run as
   it is: the grader generates its cases, the kernel only calls the student's function on
   their inputs, and the grader judges the outcomes and writes the cell's message and score
   (:mod:`odolib.autograde.trusted`). The simulator's data of the course is prepared first
   (``data_dir``, ``prepare_data``).

1. **The sandbox.** Kernels start through :class:`odolib.autograde.kernel.SandboxKernelManager`.
   Where the sandbox is unavailable, grading stops with the reason, unless the instructor
   allowed unsandboxed grading explicitly (``ODOLIB_UNSANDBOXED=1`` or
   ``c.GradingExecute.allow_unsandboxed = True``), which is logged as a warning.
2. **A dead kernel costs one cell.** nbgrader gives up on the whole notebook when its kernel
   dies (``os._exit``, a crash, the CPU or memory limit), so the submission gets no grades at
   all. Here the cell that was running gets an error output saying what happened, a fresh
   kernel is started, the cells that had run before are run again silently to restore the
   state, and grading goes on with the next cell.
3. **A hung kernel costs one cell.** At the cell timeout nbclient interrupts the kernel; code
   that ignores the interrupt (``signal.signal(SIGINT, SIG_IGN)`` and an endless loop) would
   stall every later cell for a full timeout each. Here such a kernel is killed and restored
   as in 2. At most ``max_restarts`` restarts per notebook; the cells after that are marked
   as not run (0 points).
4. **Output is bounded.** Each cell keeps at most ``max_output_bytes`` of stream and display
   output (the rest is dropped, and a line says how much); error and result outputs are
   never dropped (a failing test must stay failing) but their text is shortened. nbgrader's
   own ``LimitOutput`` only limits the number of lines, so one 50 MB line went through to the
   autograded notebook and the feedback.

A cell given an error output here scores 0 like any failing test cell (nbgrader scores a
test cell by the presence of an error output). A cell that runs out of the sandbox's scratch
space gets a line saying so under its error.
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

from jupyter_client.manager import AsyncKernelManager
from jupyter_core.utils import ensure_async, run_sync
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbclient.client import NotebookClient
from nbformat.v4 import new_code_cell, new_output
from nbgrader.preprocessors import Execute
from traitlets import Bool, Dict, Integer, Unicode

from ..grading.core import evaluate
from .kernel import SandboxKernelManager, SandboxUnavailable
from .sandbox import status, unsandboxed_allowed
from .trusted import RUNNER, Exchange, TrustedChecks, cases_for, cell_outputs, is_test_cell, parse_test_cell

__all__ = ["GradingExecute"]

ERROR_TEXT_LIMIT = 20_000  # characters kept of an error's message or a result's text


def _payload_size(content: dict) -> int:
    size = len(content.get("text", "") or "")
    for value in (content.get("data") or {}).values():
        size += len(value) if isinstance(value, str) else len(str(value))
    size += len(content.get("evalue", "") or "")
    size += sum(len(line) for line in content.get("traceback", []) or [])
    return size


def _shorten(text: str, limit: int = ERROR_TEXT_LIMIT) -> str:
    if len(text) <= limit:
        return text
    return text[:limit] + f"... [{len(text) - limit} characters cut by the grader]"


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "stopped"
    if code < 0 or code > 128:
        number = -code if code < 0 else code - 128
        try:
            name = signal.Signals(number).name
        except ValueError:
            name = f"signal {number}"
        cause = {"SIGKILL": " (the CPU-time limit, or killed)", "SIGXCPU": " (the CPU-time limit)",
                 "SIGSEGV": " (a crash)", "SIGABRT": " (an abort)"}.get(name, "")
        return f"was killed by {name}{cause}"
    return f"exited with status {code} (os._exit, sys.exit in a thread, or a crash)"


class GradingExecute(Execute):
    """Execute for grading untrusted notebooks (see the module docstring)."""

    sandbox = Bool(True, help="Run each kernel in the grading sandbox (odolib.autograde.sandbox)").tag(config=True)
    allow_unsandboxed = Bool(False, help="Grade without the sandbox where it is unavailable (also: "
                                         "ODOLIB_UNSANDBOXED=1)").tag(config=True)
    max_restarts = Integer(3, help="Kernel restarts per notebook after a dead or hung kernel").tag(config=True)
    data_dir = Unicode("", help="The simulator's data cache the kernels read (read-only): set by the course's "
                               "configuration, whatever the shell exports; empty: $ODOLIB_DATA or odolib's "
                               "default cache").tag(config=True)
    prepare_data = Bool(True, help="Generate the sequences a notebook loads (load_sequence(\"name\")) into the "
                                   "data cache before grading it (once), not in each kernel").tag(config=True)
    max_output_bytes = Integer(1_000_000, help="Stream/display output kept per cell").tag(config=True)
    error_on_timeout = Dict(default_value={
        "ename": "CellTimeoutError",
        "evalue": "this cell did not finish within the grader's time limit and was interrupted",
        "traceback": ["CellTimeoutError: this cell did not finish within the grader's time limit "
                      "and was interrupted"]}).tag(config=True)

    # ------------------------------------------------------------------ kernel manager choice

    def _choose_kernel_manager(self) -> None:
        if not self.sandbox:
            self.log.warning("grading WITHOUT the sandbox (c.GradingExecute.sandbox = False)")
            self.kernel_manager_class = AsyncKernelManager
            return
        st = status()
        if st.available:
            self.kernel_manager_class = SandboxKernelManager
            return
        if self.allow_unsandboxed or unsandboxed_allowed():
            self.log.warning("grading WITHOUT the sandbox, as allowed explicitly: %s", st.reason)
            self.kernel_manager_class = AsyncKernelManager
            return
        raise SandboxUnavailable(f"refusing to grade without the sandbox: {st.reason}. To grade "
                                 "without it anyway, set ODOLIB_UNSANDBOXED=1 (make autograde UNSANDBOXED=1).")

    # ---------------------------------------------------------------------------- execution

    def _prepare_data(self, nb) -> None:
        """The data cache of the course for the kernels, with the sequences this notebook loads."""
        if self.data_dir:
            os.environ["ODOLIB_DATA"] = os.path.realpath(os.path.expanduser(self.data_dir))
        if not self.prepare_data:
            return
        from ..sim.sequences import SEQUENCES, sequence_path
        names = set()
        for cell in nb.cells:
            if cell.cell_type == "code":
                names |= set(re.findall(r"load_sequence\(\s*['\"]([\w-]+)['\"]\s*\)", cell.source))
        for name in sorted(names & set(SEQUENCES)):
            start = time.perf_counter()
            path = sequence_path(name)  # generated (under a lock) only if the cache lacks it
            if time.perf_counter() - start > 5:
                self.log.warning("generated the sequence %s for the kernels into %s (%.0f s)", name, path,
                                 time.perf_counter() - start)

    def preprocess(self, nb, resources=None, km=None):
        self._prepare_data(nb)
        NotebookClient.__init__(self, nb, km)
        self.reset_execution_trackers()
        self._check_assign_resources(resources)
        self._choose_kernel_manager()
        self._kernel_kwargs = {}
        session_name = self.resources.get("metadata", {}).get("filename")
        if session_name:
            self._kernel_kwargs["env"] = {**os.environ, "JPY_SESSION_NAME": session_name}
        self._output_used: dict[int, int] = {}
        self._output_dropped: dict[int, int] = {}
        self._trusted = TrustedChecks(parent=self)
        self._trusted_context = None
        self._temp_exchange = None
        try:
            with self.setup_kernel(**self._kernel_kwargs):
                assert self.kc is not None
                info_msg = self.wait_for_reply(self.kc.kernel_info())
                assert info_msg
                self.nb.metadata["language_info"] = info_msg["content"]["language_info"]
                self._run_cells(resources)
        finally:
            if self._temp_exchange is not None:
                self._temp_exchange.close()
        self.set_widgets_metadata()
        return self.nb, self.resources

    # ------------------------------------------------------------- test cells verified here

    def _course_root(self) -> Path:
        root = self.config.get("CourseDirectory", {}).get("root")
        return Path(root) if root else Path.cwd()

    def _context(self):
        if self._trusted_context is None:
            student = (self.resources.get("nbgrader") or {}).get("student") or "unknown-student"
            root = self._course_root()
            self._trusted_context = (self._trusted.context(student, root), self._trusted.folder(root))
        return self._trusted_context

    def _exchange(self) -> Exchange:
        exchange = getattr(self.km, "exchange", None)
        if exchange is None:
            if self._temp_exchange is None:
                self._temp_exchange = Exchange.temporary()
            exchange = self._temp_exchange
        return exchange

    def _run_trusted(self, cell, index: int, calls) -> None:
        """A test cell of check() calls, verified by the grader (odolib.autograde.trusted): the
        cases are made here, the kernel only runs the student's function on their inputs."""
        ctx, folder = self._context()
        results, outcomes = [], []
        started = time.perf_counter()
        kernel_time = 0.0
        for call in calls:
            ex, cases, label = cases_for(call, ctx, folder)
            exchange = self._exchange()
            request, result = exchange.request(ex, call.function, cases)
            runner = new_code_cell(RUNNER.format(request=str(request)))
            try:
                start = time.perf_counter()
                self.execute_cell(runner, index, store_history=False)
                kernel_time += time.perf_counter() - start
                outs = exchange.result(result, len(cases), call.function)
            finally:
                self.nb.cells[index] = cell  # nbclient puts the executed (runner) cell in its place
                exchange.done(request, result)
                self._output_dropped.pop(index, None)
                self._output_used.pop(index, None)
            results.append(evaluate(ex, call.function, cases, outs, label))
            outcomes.append(outs)
        points = float(cell.metadata["nbgrader"].get("points", 0) or 0)
        cell.outputs, score = cell_outputs(results, outcomes, points)
        self.log.info("cell %d (%s): verified by the grader, %g of %g (%.1f s, %.1f s of them in the kernel)",
                      index, cell.metadata["nbgrader"].get("grade_id"), score, points,
                      time.perf_counter() - started, kernel_time)

    def _run_cells(self, resources) -> None:
        ran: list[int] = []  # cells that ran to the end in the current kernel's history
        restarts = 0
        stopped: str | None = None
        for index, cell in enumerate(self.nb.cells):
            if cell.cell_type != "code" or not cell.source.strip():
                continue
            if stopped is not None:
                cell.outputs = [self._error("NotRun", stopped)]
                continue
            calls = parse_test_cell(cell.source) if self._trusted.enabled and is_test_cell(cell) else None
            try:
                if calls:
                    self._run_trusted(cell, index, calls)
                else:
                    self.preprocess_cell(cell, resources, index)
            except DeadKernelError:
                failure = self._error("KernelDied", f"the kernel {_describe_exit(self._exit_status())} while "
                                      "this cell ran, so this cell scores 0; the grader started a new "
                                      "kernel and re-ran the cells before this one")
                self._stop_kernel()
            except CellTimeoutError:
                failure = self._error("CellTimeoutError", f"this cell did not finish within {self.timeout or '?'} s "
                                      "and ignored the interrupt, so this cell scores 0; the grader stopped "
                                      "its kernel, started a new one and re-ran the cells before this one")
                self._stop_kernel()
            else:
                self._note_dropped(cell, index)
                self._note_out_of_space(cell)
                if not calls:  # a verified test cell changes nothing in the kernel to restore
                    ran.append(index)
                continue
            self._note_dropped(cell, index)
            cell.outputs.append(failure)
            self.log.warning("cell %d: %s: %s", index, failure.ename, failure.evalue)
            restarts += 1
            if restarts > self.max_restarts:
                stopped = (f"not run: the kernel had to be restarted {restarts} times (the limit is "
                           f"{self.max_restarts}), so the remaining cells score 0")
            elif not self._restore(ran):
                stopped = ("not run: after a restart the kernel could not be brought back to the state "
                           "before the failed cell, so the remaining cells score 0")
            if stopped is not None:
                self.log.warning("%s", stopped)

    def _error(self, ename: str, evalue: str):
        return new_output("error", ename=ename, evalue=evalue, traceback=[f"{ename}: {evalue}"])

    def _exit_status(self) -> int | None:
        km = self.km
        if km is None:
            return None
        if isinstance(km, SandboxKernelManager):
            return km.exit_status
        process = getattr(km.provisioner, "process", None)
        return None if process is None else process.poll()

    async def _async_cleanup_kernel(self) -> None:
        if self.km is None:  # already stopped (restart limit reached, or a failed restore)
            return
        await super()._async_cleanup_kernel()

    _cleanup_kernel = run_sync(_async_cleanup_kernel)

    async def _async_stop_kernel(self) -> None:
        """Kill the current kernel at once (no polite shutdown request) and drop its client."""
        if self.km is not None:
            try:
                if self.km.has_kernel:
                    await ensure_async(self.km.shutdown_kernel(now=True))
            except Exception as exc:  # already gone
                self.log.debug("kernel shutdown: %s", exc)
        await self._async_cleanup_kernel()

    _stop_kernel = run_sync(_async_stop_kernel)

    def _restore(self, ran: list[int]) -> bool:
        """A new kernel, with the cells of ``ran`` executed again (outputs discarded)."""
        try:
            self.km = self.create_kernel_manager()
            self.start_new_kernel(**self._kernel_kwargs)
            self.start_new_kernel_client()
            assert self.kc is not None
            self.wait_for_reply(self.kc.kernel_info())
            for index in ran:
                cell = self.nb.cells[index]
                reply = self.wait_for_reply(self.kc.execute(cell.source, store_history=True), cell)
                if reply is None:
                    return False
        except (DeadKernelError, CellTimeoutError, RuntimeError) as exc:
            self.log.warning("restoring the kernel failed: %s", exc)
            return False
        return True

    # ------------------------------------------------------------------------ output limit

    def output(self, outs, msg, display_id, cell_index):
        content = msg.get("content", {})
        kind = msg.get("msg_type")
        if kind in ("error", "execute_result"):  # never dropped: they decide the score
            msg = {**msg, "content": _shortened_content(content)}
            return super().output(outs, msg, display_id, cell_index)
        size = _payload_size(content)
        used = self._output_used.get(cell_index, 0)
        room = self.max_output_bytes - used
        if size <= room:
            self._output_used[cell_index] = used + size
            return super().output(outs, msg, display_id, cell_index)
        self._output_used[cell_index] = self.max_output_bytes
        if kind == "stream" and room > 0:
            self._output_dropped[cell_index] = self._output_dropped.get(cell_index, 0) + size - room
            msg = {**msg, "content": {**content, "text": content.get("text", "")[:room]}}
            return super().output(outs, msg, display_id, cell_index)
        self._output_dropped[cell_index] = self._output_dropped.get(cell_index, 0) + size
        return None

    def _note_out_of_space(self, cell) -> None:
        """A clear line under an error that says the sandbox's scratch space ran out."""
        for output in list(cell.get("outputs", [])):
            if output.get("output_type") != "error":
                continue
            text = f"{output.get('ename', '')}: {output.get('evalue', '')}"
            if re.search(r"No space left on device|Errno 28|requested and \d+ written|Disk quota exceeded", text):
                limits = self.km.limits if isinstance(self.km, SandboxKernelManager) else None
                sizes = (f" (working folder {limits.workdir_size // 2**20} MiB, /tmp {limits.tmp_size // 2**20} MiB, "
                         f"generated data {limits.data_size // 2**20} MiB)" if limits else "")
                cell.outputs.append(new_output("stream", name="stdout", text=(
                    f"[grader] this cell ran out of disk space in the grading sandbox{sizes}: the grader gives "
                    "each submission small private scratch folders. Files written while graded must stay small; "
                    "simulator data should come from the course's data cache (the instructor runs `make data`).\n")))
                self.log.warning("cell ran out of space in the sandbox: %s", text[:200])
                return

    def _note_dropped(self, cell, index: int) -> None:
        dropped = self._output_dropped.pop(index, 0)
        if dropped:
            cell.outputs.append(new_output("stream", name="stdout", text=(
                f"[grader] {dropped:,} characters of this cell's output were dropped (the limit is "
                f"{self.max_output_bytes:,} per cell)\n")))


def _shortened_content(content: dict) -> dict:
    out = dict(content)
    if "evalue" in out:
        out["evalue"] = _shorten(out["evalue"] or "")
    if "traceback" in out:
        lines, total = [], 0
        for line in out["traceback"] or []:
            if total > ERROR_TEXT_LIMIT:
                lines.append("... [traceback cut by the grader]")
                break
            lines.append(_shorten(line))
            total += len(lines[-1])
        out["traceback"] = lines
    if "data" in out:
        out["data"] = {k: _shorten(v) if isinstance(v, str) else v for k, v in out["data"].items()}
    return out
