"""Start the IPython kernel of a graded notebook: ``python -m odolib.grading.boot -f FILE``.

The same as ``python -m ipykernel_launcher``, except that the checker's guard and runner are
imported first, before any cell of the submission runs, so that they hold the real
``sys.setprofile`` and friends (see :mod:`odolib.grading.guard`). The grading sandbox starts
every kernel this way (:class:`odolib.autograde.kernel.SandboxKernelManager`).
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    if sys.path and (sys.path[0] == "" or Path(sys.path[0]) == Path.cwd()):
        del sys.path[0]  # as ipykernel_launcher: the working directory is added back by IPython

    import odolib.grading.guard  # noqa: F401
    import odolib.grading.remote  # noqa: F401
    from ipykernel import kernelapp

    kernelapp.launch_new_instance()
