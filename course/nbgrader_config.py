"""nbgrader configuration of the odometry course (the instructor's course root).

Run nbgrader from this directory (``cd course``) or through the Makefile at the repository root.
"""

import os

c = get_config()  # noqa: F821  (provided by nbgrader / traitlets)

HERE = os.path.dirname(os.path.abspath(__file__))

c.CourseDirectory.course_id = os.environ.get("ODOLIB_COURSE_ID", "odometry")
c.CourseDirectory.root = HERE
# The nbgrader source lives in ../solutions, the generated release in ../exercises (committed).
c.CourseDirectory.source_directory = "../solutions"
c.CourseDirectory.release_directory = "../exercises"
# The gradebook stores hidden test source in plain text: it stays in course/ and is git-ignored.
c.CourseDirectory.db_url = os.environ.get(
    "NBGRADER_DB_URL", "sqlite:///" + os.path.join(HERE, "gradebook.db"))

# The exchange (for release_assignment / collect on a shared machine or JupyterHub).
c.Exchange.root = os.environ.get("NBGRADER_EXCHANGE", os.path.join(HERE, "exchange"))

# zip_collect (submissions downloaded from an LMS as a zip): the file name must tell the student id
# and the notebook (the expression is matched against the full path). Default: "<student_id>_<notebook>.ipynb", e.g. "alice_m00_foundations.ipynb".
# For Moodle/Canvas/Blackboard names, adapt this regular expression (see course/README.md).
c.ZipCollectApp.collector_plugin = "nbgrader.plugins.zipcollect.FileNameCollectorPlugin"
c.FileNameCollectorPlugin.named_regexp = os.environ.get(
    "ODOLIB_ZIP_REGEXP", r".*[/\\](?P<student_id>[A-Za-z0-9][A-Za-z0-9.@-]*)_(?P<file_id>m\d\d_\w+\.ipynb)$")

# Students of the class. Add yours here or with `nbgrader db student add`.
c.CourseDirectory.ignore = [".ipynb_checkpoints", "*.pyc", "__pycache__", "feedback",
                            # files a browser would run as script: the formgrader serves every file of an
                            # autograded submission from your Jupyter origin, so they are never copied there
                            "*.html", "*.htm", "*.xhtml", "*.shtml", "*.svg", "*.svgz", "*.xml", "*.xsl", "*.js",
                            "*.mjs", "*.css", "*.swf", "*.pdf"]

# Generated stub of every solution region (keeps the typed signature and docstring above it).
c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\nraise NotImplementedError()"}
c.ClearSolutions.text_stub = "YOUR ANSWER HERE"

# Each cell of a submission gets at most this many seconds when autograded; the checks have
# their own, shorter limits, so one endless loop costs one test cell, not the notebook.
c.ExecutePreprocessor.timeout = int(os.environ.get("ODOLIB_CELL_TIMEOUT", "180"))
c.Execute.timeout = int(os.environ.get("ODOLIB_CELL_TIMEOUT", "180"))
c.Execute.interrupt_on_timeout = True

# Feedback never shows hidden test source or tracebacks (see odolib/autograde/feedback.py).
c.GenerateFeedback.preprocessors = [
    "nbgrader.preprocessors.GetGrades",
    "odolib.autograde.redact.RedactHiddenTests",  # hidden tests a submission printed while graded
    "nbgrader.preprocessors.ClearHiddenTests",
    "odolib.autograde.feedback.StripTracebacks",
    "odolib.autograde.sanitize.SanitizeSubmission",
    "nbconvert.preprocessors.CSSHTMLHeaderPreprocessor",
]

# ---- Submissions are shown only as sanitised HTML (odolib/autograde/sanitize.py; course/README.md, section 7) ----
# A student's markdown and outputs could otherwise run script in the formgrader (on your
# authenticated Jupyter origin) and in the feedback. The autograded notebook itself is stored
# sanitised (the formgrader renders that file), every HTML export of this configuration sanitises
# again, and the feedback HTML carries a Content-Security-Policy that lets only its template's
# own scripts (MathJax) run.
c.HTMLExporter.sanitize_html = True
c.HTMLExporter.preprocessors = ["odolib.autograde.sanitize.SanitizeSubmission"]
c.GenerateFeedback.exporter_class = "odolib.autograde.sanitize.FeedbackExporter"

# ---- Safe grading (odolib/autograde; see "Safe and parallel grading" in course/README.md) ----
# Every submission's kernel runs in the grading sandbox (bubblewrap namespaces, a separate
# unprivileged user, resource limits, no network): odolib.autograde.execute.GradingExecute replaces
# nbgrader's Execute. Without a usable sandbox, grading stops with the reason, unless
# ODOLIB_UNSANDBOXED=1 allows grading without it. A dead or hung kernel costs one cell, not the
# notebook; output is capped per cell. Limits: ODOLIB_GRADING_MEMORY (default 4G),
# ODOLIB_GRADING_CPU (1200 s), ... (odolib/autograde/sandbox.py, class Limits).
c.Autograde.sanitize_preprocessors = [
    "odolib.autograde.testcells.RepairCellIds",       # a cell id that breaks the schema no longer stops grading
    "nbgrader.preprocessors.ClearOutput",
    "nbgrader.preprocessors.DeduplicateIds",
    "nbgrader.preprocessors.OverwriteKernelspec",
    "odolib.autograde.testcells.RepairMetadata",      # invented/renamed grade_ids no longer break grading
    "nbgrader.preprocessors.OverwriteCells",
    "nbgrader.preprocessors.CheckCellMetadata",
]
c.Autograde.autograde_preprocessors = [
    "odolib.autograde.execute.GradingExecute",        # sandboxed kernel, restarts, output cap
    "nbgrader.preprocessors.IgnorePattern",
    "nbconvert.preprocessors.ClearMetadataPreprocessor",
    "nbgrader.preprocessors.LimitOutput",
    "nbgrader.preprocessors.SaveAutoGrades",
    "odolib.autograde.testcells.ScoreMissingTests",   # deleted/stripped test cells: 0 points and a note
    "nbgrader.preprocessors.AssignLatePenalties",
    "nbgrader.preprocessors.CheckCellMetadata",
    "odolib.autograde.sanitize.SanitizeSubmission",  # the file the formgrader renders: sanitised
]
c.GradingExecute.max_restarts = int(os.environ.get("ODOLIB_MAX_RESTARTS", "3"))
# The simulator's data the graded notebooks read: this course's cache (the one `make data` fills),
# found from this file whatever the shell exports, mounted read-only into every kernel; a sequence a
# notebook loads that the cache lacks is generated there once, before grading, not in each kernel.
c.GradingExecute.data_dir = os.path.join(os.path.dirname(HERE), ".odolib-data")

# ---- Test cells verified by the grader (odolib/autograde/trusted.py; course/README.md, section 7) ----
# Every test cell of check() calls is judged in the grader's own process: the hidden cases come
# from this folder (never released, never installed), seeded by the course secret and the student
# id; the kernel only runs the student's function on their inputs. The secret is created on the
# first autograde as <course root>/.course-secret (mode 600, git-ignored): keep it, regrades need
# it. Generated hidden sequences are cached in <course root>/.grading-cache (never shown to a kernel).
c.TrustedChecks.hidden_cases = os.path.join(HERE, "hidden")
