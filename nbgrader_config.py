"""Points nbgrader (and the formgrader of `make lab`, started here) at the course root."""

import os

c = get_config()  # noqa: F821
c.CourseDirectory.root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "course")
