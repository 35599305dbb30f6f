"""nbgrader preprocessor for the feedback returned to students.

nbgrader's default feedback HTML shows the autograded notebook as it ran, i.e. with the hidden
test source restored and the full tracebacks of failing cells (nbgrader issues #917, #1363).
The course's ``GenerateFeedback.preprocessors`` therefore adds nbgrader's own
``ClearHiddenTests`` and this ``StripTracebacks``: every error output keeps only its one-line
``ExceptionName: message`` (for a failed check, the message in words), no frames, no source.
"""

from __future__ import annotations

from nbconvert.preprocessors import Preprocessor
from traitlets import Bool

__all__ = ["StripTracebacks"]


class StripTracebacks(Preprocessor):
    """Replace the traceback of every error output by its ``ename: evalue`` line."""

    # nbconvert preprocessors are disabled unless enabled; nbgrader registers this one by name
    # without enabling it, so it must be on by default.
    enabled = Bool(True).tag(config=True)

    def preprocess_cell(self, cell, resources, index):
        if cell.get("cell_type") == "code":
            for output in cell.get("outputs", []):
                if output.get("output_type") == "error":
                    output["traceback"] = [f"{output.get('ename', 'Error')}: {output.get('evalue', '')}"]
        return cell, resources
