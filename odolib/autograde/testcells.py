"""Test cells a submission deleted or whose nbgrader metadata it changed.

nbgrader finds the graded cells of a submitted notebook by their metadata (``grade_id``) and
restores their source from the gradebook. A student who deletes a test cell, strips its
metadata or renames its ``grade_id`` escapes that: with nbgrader 0.9.6 a missing cell was
left without a score ("needs manual grade", easily overlooked), and a ``grade_id`` the
gradebook does not know made the whole notebook fail to grade. Two preprocessors close this:

``RepairCellIds`` (first in ``Autograde.sanitize_preprocessors``) gives a fresh id to a cell
    whose id breaks the notebook schema, which would otherwise stop the whole notebook from
    being graded.
``RepairMetadata`` (in ``Autograde.sanitize_preprocessors``, before ``OverwriteCells``)
    removes nbgrader metadata that names no cell of the gradebook (an invented or renamed
    ``grade_id``, or a graded cell without one), so that the notebook can be graded at all.
    The cell stays, as an ordinary cell.
``ScoreMissingTests`` (in ``Autograde.autograde_preprocessors``, after ``SaveAutoGrades``)
    gives 0 points to every graded cell of the gradebook that the submission lacks, clears its
    "needs manual grade" flag, and puts a note at the top of the notebook (and so of the
    feedback) that names the cells and says why they scored 0.

The integrity report (:mod:`odolib.autograde.integrity`) lists the same cells for the
instructor. To restore deleted test cells and grade them instead, set
``c.OverwriteCells.add_missing_cells = True`` (nbgrader's own option); then nothing is missing
here.
"""

from __future__ import annotations

import re
import uuid

from nbformat.v4 import new_markdown_cell
from nbgrader.api import Gradebook, MissingEntry
from nbgrader.preprocessors import NbGraderPreprocessor

__all__ = ["RepairCellIds", "RepairMetadata", "ScoreMissingTests", "NOTE_MARK"]

#: marks the note cell this module adds (so that it is added once, and tests can find it)
NOTE_MARK = "odolib-missing-tests"


def _nbgrader(cell) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {}) or {}


def _graded_kind(meta: dict) -> bool:
    return any(meta.get(flag) for flag in ("grade", "solution", "locked", "task"))


_CELL_ID = re.compile(r"[a-zA-Z0-9_-]{1,64}\Z")


class RepairCellIds(NbGraderPreprocessor):
    """Give a new id to every cell whose id is not a valid, unique nbformat cell id.

    nbgrader validates the notebook after each preprocessor, so one cell id that breaks the
    schema (an id edited outside JupyterLab, or one carrying markup) made the whole submission
    fail to grade. It runs first among ``Autograde.sanitize_preprocessors``."""

    def preprocess(self, nb, resources):
        seen: set[str] = set()
        repaired = 0
        for index, cell in enumerate(nb.cells):
            cell_id = cell.get("id")
            if cell_id is None:
                continue
            if not isinstance(cell_id, str) or not _CELL_ID.match(cell_id) or cell_id in seen:
                cell["id"] = f"repaired-{index}-{uuid.uuid4().hex[:8]}"
                repaired += 1
            seen.add(cell["id"])
        if repaired:
            self.log.warning("%s: gave %d cell(s) a new id (not a valid or unique cell id)",
                             resources.get("nbgrader", {}).get("student"), repaired)
        return nb, resources


class RepairMetadata(NbGraderPreprocessor):
    """Strip nbgrader metadata that names no cell of the gradebook (see the module docstring)."""

    def preprocess(self, nb, resources):
        nbg = resources["nbgrader"]
        with Gradebook(nbg["db_url"]) as gb:
            try:
                notebook = gb.find_notebook(nbg["notebook"], nbg["assignment"])
            except MissingEntry:
                return nb, resources
            known = {cell.name for cell in notebook.source_cells}
        repaired = []
        for cell in nb.cells:
            meta = _nbgrader(cell)
            if not meta or not _graded_kind(meta):
                continue
            grade_id = meta.get("grade_id")
            if grade_id in known:
                continue
            del cell.metadata["nbgrader"]
            repaired.append(str(grade_id))
        if repaired:
            self.log.warning("%s: removed nbgrader metadata naming no cell of the gradebook: %s",
                             nbg.get("student"), ", ".join(repaired))
        resources.setdefault("odolib", {})["unknown_grade_ids"] = repaired
        return nb, resources


class ScoreMissingTests(NbGraderPreprocessor):
    """0 points and a note for the graded cells a submission lacks (see the module docstring)."""

    def preprocess(self, nb, resources):
        nbg = resources["nbgrader"]
        present = {_nbgrader(c).get("grade_id") for c in nb.cells if _nbgrader(c).get("grade")}
        missing = []
        with Gradebook(nbg["db_url"]) as gb:
            try:
                submission = gb.find_submission_notebook(nbg["notebook"], nbg["assignment"], nbg["student"])
            except MissingEntry:
                return nb, resources
            for grade in submission.grades:
                if grade.name in present:
                    continue
                grade.auto_score = 0.0
                grade.needs_manual_grade = False
                missing.append((grade.name, grade.max_score, grade.cell.cell_type))
            if missing:
                gb.db.commit()
        if missing:
            self.log.warning("%s: graded cells missing from the submission score 0: %s", nbg.get("student"),
                             ", ".join(name for name, _, _ in missing))
            nb.cells = [c for c in nb.cells if c.get("metadata", {}).get(NOTE_MARK) is None]
            nb.cells.insert(0, _note(missing))
        return nb, resources


def _note(missing: list[tuple[str, float, str]]) -> object:
    lines = [f"- `{name}` ({'test' if kind == 'code' else 'written answer'}, {points:g} "
             f"point{'s' if points != 1 else ''})" for name, points, kind in missing]
    text = ("**Note from the grader:** these graded cells were not found in your submission, so they "
            "score 0:\n\n" + "\n".join(lines) + "\n\nA graded cell is recognised by its metadata; it "
            "goes missing when the cell is deleted, or its metadata is removed or changed (e.g. by "
            "copying the cell, or editing the notebook outside JupyterLab). Talk to your instructor "
            "if this was an accident: fetching a fresh copy of the assignment and pasting your code "
            "into it fixes it.")
    cell = new_markdown_cell(text)
    cell.metadata[NOTE_MARK] = [name for name, _, _ in missing]
    return cell
