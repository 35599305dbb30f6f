"""RedactHiddenTests (feedback): hidden test lines printed by a submission are blanked out of every
kind of output, other output is left alone."""

from __future__ import annotations

import nbformat

from odolib.autograde.redact import RedactHiddenTests, hidden_lines

HIDDEN = 'check("m00.se2", se2, cases="hidden", seed=7)'


def _notebook():
    test = nbformat.v4.new_code_cell(
        'check("m00.se2", se2, cases="basic")\n### BEGIN HIDDEN TESTS\n' + HIDDEN + "\n)\n### END HIDDEN TESTS")
    snoop = nbformat.v4.new_code_cell("print(In)")
    snoop.outputs = [
        nbformat.v4.new_output("stream", name="stdout", text=f"['', '{HIDDEN}']\nx = 1\n"),
        nbformat.v4.new_output("execute_result", data={"text/plain": f"'{HIDDEN}'", "text/html": f"<b>{HIDDEN}</b>"},
                               execution_count=3),
        nbformat.v4.new_output("error", ename="ValueError", evalue=HIDDEN, traceback=[f"line: {HIDDEN}"]),
    ]
    nb = nbformat.v4.new_notebook()
    nb.cells = [test, snoop]
    return nb


def test_hidden_lines_skip_short_ones():
    assert hidden_lines(_notebook()) == [HIDDEN]  # ")" is too short to be worth blanking


def test_every_output_is_redacted_and_nothing_else():
    redact = RedactHiddenTests()
    assert redact.enabled, "nbgrader registers it by name, without enabling it"
    nb, _ = redact(_notebook(), {})
    stream, result, error = nb.cells[1].outputs
    assert stream["text"] == "['', '[hidden test]']\nx = 1\n"
    assert result["data"] == {"text/plain": "'[hidden test]'", "text/html": "<b>[hidden test]</b>"}
    assert error["evalue"] == "[hidden test]" and error["traceback"] == ["line: [hidden test]"]
    assert HIDDEN in nb.cells[0].source, "the source is ClearHiddenTests' job"
