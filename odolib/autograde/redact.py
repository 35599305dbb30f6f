"""Feedback preprocessor: hidden test source printed by a submission is blanked out.

nbgrader's ``ClearHiddenTests`` removes the hidden part of each test cell's *source* from the
feedback. While grading, though, the hidden tests run in the student's kernel, and a cell the
student added after them can print them (``print(In[-2])``, ``_ih``, the history), so they
would reach the student in the feedback's *outputs*. ``RedactHiddenTests`` (placed before
``ClearHiddenTests``) collects every hidden test line of the notebook and replaces it in every
output by ``[hidden test]``. (Inside the sandbox the notebook file itself, which holds the
restored hidden tests, is not visible to the kernel.)
"""

from __future__ import annotations

from nbconvert.preprocessors import Preprocessor
from traitlets import Bool, Integer, Unicode

__all__ = ["RedactHiddenTests", "hidden_lines"]


def hidden_lines(nb, begin: str = "BEGIN HIDDEN TESTS", end: str = "END HIDDEN TESTS",
                 shortest: int = 12) -> list[str]:
    """The stripped lines between the hidden-test markers of all cells (longest first), except
    lines shorter than ``shortest`` characters (``)``, ``else:``), which would blank out
    harmless output."""
    lines: set[str] = set()
    for cell in nb.cells:
        inside = False
        for line in cell.get("source", "").split("\n"):
            if begin in line:
                inside = True
            elif end in line:
                inside = False
            elif inside and len(line.strip()) >= shortest:
                lines.add(line.strip())
    return sorted(lines, key=len, reverse=True)


class RedactHiddenTests(Preprocessor):
    """Replace hidden test lines in every output by ``[hidden test]`` (see module docstring)."""

    # nbconvert preprocessors are disabled unless enabled; nbgrader registers this one by name
    enabled = Bool(True).tag(config=True)
    begin_delimeter = Unicode("BEGIN HIDDEN TESTS").tag(config=True)
    end_delimeter = Unicode("END HIDDEN TESTS").tag(config=True)
    shortest = Integer(12, help="Hidden lines shorter than this are not redacted").tag(config=True)

    def preprocess(self, nb, resources):
        self._lines = hidden_lines(nb, self.begin_delimeter, self.end_delimeter, self.shortest)
        if not self._lines:
            return nb, resources
        return super().preprocess(nb, resources)

    def _clean(self, text):
        if not isinstance(text, str):
            return text
        for line in self._lines:
            if line in text:
                text = text.replace(line, "[hidden test]")
        return text

    def preprocess_cell(self, cell, resources, index):
        if cell.get("cell_type") != "code":
            return cell, resources
        for output in cell.get("outputs", []):
            if "text" in output:
                output["text"] = self._clean(output["text"])
            if "data" in output:
                for key, value in list(output["data"].items()):
                    output["data"][key] = self._clean(value)
            if "evalue" in output:
                output["evalue"] = self._clean(output["evalue"])
            if "traceback" in output:
                output["traceback"] = [self._clean(line) for line in output["traceback"]]
        return cell, resources
