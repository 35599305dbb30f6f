"""The nbgrader configuration of `make lab` (and of the formgrader it serves): the course's own.

JupyterLab runs at the repository root; nbgrader reads this file, which loads
course/nbgrader_config.py, so that the formgrader's buttons grade and render exactly as
`make autograde` and `make feedback` do (sandboxed kernels, verified test cells, sanitised HTML).
"""

import os

c = get_config()  # noqa: F821
load_subconfig(os.path.join(os.path.dirname(os.path.abspath(__file__)), "course", "nbgrader_config.py"))  # noqa: F821
