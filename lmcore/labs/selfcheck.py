"""Self-checks for the lab exercises: a failed check says so and lets Run All go on.

An exercise notebook follows each answer with a self-check cell::

    with self_check("question 1"):
        assert math.isclose(a_t, 5 / 9), "Hint: a_t is the fraction of rays with a return."
        print("correct: a_t = 0.5556")

Run by a student, a check that fails prints one line (``question 1: not right yet. Hint:
...``) instead of raising, and an answer not written yet (a ``NameError`` for its name, or a
function that still returns nothing) prints ``question 1: not answered yet``: the rest of
the notebook still runs, as Run All should. Run by nbgrader (``nbgrader autograde`` and
``nbgrader validate`` set ``NBGRADER_EXECUTION``), the same failure is raised, so the cell
scores no points.
"""

from __future__ import annotations

import os

__all__ = ["self_check", "grading"]


def grading() -> bool:
    """Whether nbgrader is executing the notebook (autograde or validate)."""
    return bool(os.environ.get("NBGRADER_EXECUTION"))


class self_check:
    """Context manager around one self-check: report a failure in a line, or raise it.

    Parameters
    ----------
    question : str
        What the check is about, as the notebook names it (``"question 2"``).

    Notes
    -----
    Every exception inside the block is reported (an answer can fail in any way); under
    nbgrader (:func:`grading`) none is swallowed.
    """

    def __init__(self, question: str):
        self.question = question
        #: whether the block ran to its end (False after a reported failure)
        self.passed = False

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.passed = True
            return False
        if grading() or not issubclass(exc_type, Exception):
            return False  # nbgrader scores the failure; Ctrl-C stays an interrupt
        if issubclass(exc_type, (NameError, NotImplementedError)):
            print(f"{self.question}: not answered yet ({exc_type.__name__}: {exc})")
        elif issubclass(exc_type, AssertionError):
            print(f"{self.question}: not right yet. {exc}")
        else:
            print(f"{self.question}: the answer raised {exc_type.__name__}: {exc}")
        return True
