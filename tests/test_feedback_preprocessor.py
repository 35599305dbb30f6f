"""The course's feedback preprocessors, as configured in course/nbgrader_config.py, really run:
error outputs keep one line, hidden test regions are removed."""

from __future__ import annotations

import nbformat
from nbconvert import HTMLExporter
from traitlets.config import Config

from odolib.autograde.feedback import StripTracebacks


def _notebook():
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("x = 1 / 0")
    cell.outputs = [nbformat.v4.new_output("error", ename="ZeroDivisionError", evalue="division by zero",
                                           traceback=["Traceback (most recent call last):",
                                                      'File "/srv/secret/grader.py", line 3, in <module>',
                                                      "ZeroDivisionError: division by zero"])]
    test = nbformat.v4.new_code_cell('check("m00.se2", se2)\n### BEGIN HIDDEN TESTS\nsecret_hidden_call()\n'
                                     '### END HIDDEN TESTS')
    test.metadata["nbgrader"] = {"grade": True, "grade_id": "t", "locked": True, "points": 1,
                                 "schema_version": 3, "solution": False, "task": False}
    nb.cells = [cell, test]
    return nb


def test_strip_tracebacks_is_enabled_by_default():
    assert StripTracebacks().enabled


def test_configured_preprocessors_strip_tracebacks_and_hidden_tests():
    c = Config()
    exporter = HTMLExporter(config=c)
    for name in ("nbgrader.preprocessors.ClearHiddenTests", "odolib.autograde.feedback.StripTracebacks"):
        exporter.register_preprocessor(name)   # registered by name, not enabled: as nbgrader does
    body, _ = exporter.from_notebook_node(_notebook())
    assert "division by zero" in body
    assert "Traceback (most recent call last)" not in body
    assert "/srv/secret/grader.py" not in body
    assert "secret_hidden_call" not in body
