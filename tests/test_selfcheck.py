"""lmcore.labs.selfcheck: a failed self-check is one line for a student and an error for nbgrader."""

from __future__ import annotations

import pytest

from lmcore.labs.selfcheck import grading, self_check


@pytest.fixture
def student(monkeypatch):
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)


def test_a_passing_check_prints_nothing_of_its_own(student, capsys):
    with self_check("question 1") as check:
        assert 1 + 1 == 2
    assert check.passed and capsys.readouterr().out == ""


@pytest.mark.parametrize("error, said", [
    (NameError("name 'a_t' is not defined"), "question 1: not answered yet (NameError: name 'a_t' is not defined)"),
    (AssertionError("Hint: count the returns."), "question 1: not right yet. Hint: count the returns."),
    (TypeError("unsupported operand"), "question 1: the answer raised TypeError: unsupported operand"),
])
def test_a_failing_check_is_one_line_for_a_student(student, capsys, error, said):
    with self_check("question 1") as check:
        raise error
    assert not check.passed and capsys.readouterr().out == said + "\n"


@pytest.mark.parametrize("mode", ["autograde", "validate"])
def test_under_nbgrader_the_failure_is_raised(monkeypatch, mode):
    monkeypatch.setenv("NBGRADER_EXECUTION", mode)
    assert grading()
    with pytest.raises(AssertionError, match="Hint"):
        with self_check("question 1"):
            raise AssertionError("Hint: count the returns.")


def test_an_interrupt_is_never_swallowed(student):
    with pytest.raises(KeyboardInterrupt):
        with self_check("question 1"):
            raise KeyboardInterrupt
