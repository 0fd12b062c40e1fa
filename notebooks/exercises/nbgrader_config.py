# nbgrader settings for the lmcore exercises: copy this file into your course folder (beside
# source/), or merge its lines into your own nbgrader_config.py.
c = get_config()  # noqa: F821 (nbgrader provides get_config)

# The stub of an answer: "..." instead of nbgrader's default `raise NotImplementedError()`.
# An unanswered cell then raises nothing, its self-check (lmcore.labs.selfcheck.self_check) prints
# "not answered yet", and Run All goes on. Under `nbgrader autograde` the self-checks raise,
# so an unanswered question scores 0. scripts/make_student_notebooks.py uses the same stub.
c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\n..."}
c.ClearSolutions.text_stub = "YOUR ANSWER HERE"
# the wall episode and the gamma sweep take seconds; a notebook never needs minutes
c.ExecutePreprocessor.timeout = 600

# `nbgrader autograde` warns "Attribute 'checksum' for cell ... has changed!" for every locked
# test cell with hidden tests: the checksum it stored was computed with the hidden tests, the
# released cell has them removed (nbgrader issue 1961). This OverwriteCells puts the hidden
# tests back first when the submitted cell is exactly the released one, so nothing is reported;
# a cell a student did change is still reported (and restored) as before.
from nbgrader.converters.autograde import Autograde  # noqa: E402
from nbgrader.preprocessors import ClearHiddenTests, OverwriteCells  # noqa: E402
from nbgrader.utils import is_locked  # noqa: E402


class ReleasedTestCells(OverwriteCells):
    """OverwriteCells that knows a released test cell lacks its hidden tests."""

    def preprocess_cell(self, cell, resources, cell_index):
        grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
        if grade_id is not None and is_locked(cell):
            try:
                source = self.gradebook.find_source_cell(grade_id, self.notebook_id,
                                                         self.assignment_id)
            except Exception:  # not in the gradebook: OverwriteCells says so
                source = None
            if source is not None and source.locked:
                released = type(cell)(source=source.source, cell_type=source.cell_type,
                                      metadata={})
                if (ClearHiddenTests()._remove_hidden_test_region(released)
                        and cell.source == released.source):
                    cell.source = source.source
        return super().preprocess_cell(cell, resources, cell_index)


c.Autograde.sanitize_preprocessors = [
    ReleasedTestCells if p is OverwriteCells else p
    for p in Autograde.class_traits()["sanitize_preprocessors"].default()]
