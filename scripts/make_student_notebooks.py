"""Generate the student exercise notebooks from the nbgrader-style solution notebooks.

For every ``notebooks/exercises/solutions/*.ipynb`` this writes
``notebooks/exercises/student/<same name>`` in which

* every region between a ``### BEGIN SOLUTION`` and a ``### END SOLUTION`` line is replaced
  by the stub, indented like the ``BEGIN`` line: ``# YOUR CODE HERE`` and ``...`` in code
  cells, ``YOUR ANSWER HERE`` in markdown cells. That is what ``nbgrader
  generate_assignment`` does with notebooks/exercises/nbgrader_config.py, whose code stub
  is ``...`` instead of nbgrader's default ``raise NotImplementedError()``: an unanswered
  cell then raises nothing, its self-check (``lmcore.labs.selfcheck.self_check``) says "not
  answered yet", and Run All goes on;
* every region between ``### BEGIN HIDDEN TESTS`` and ``### END HIDDEN TESTS`` is removed,
  markers included (nbgrader's ClearHiddenTests: the grader keeps them, the student does
  not see them);
* outputs and execution counts are stripped;
* the notebook metadata is reduced to the kernelspec and each cell's metadata to its
  ``nbgrader`` entry (solution / grade cells, so the student version still grades).

The output is deterministic (nbformat's canonical JSON: sorted keys, indent 1, trailing
newline), so running the script twice gives byte-identical files.

Usage::

    python scripts/make_student_notebooks.py           # (re)write the student notebooks
    python scripts/make_student_notebooks.py --check   # exit 1 naming stale student files

Exit status: 0 on success (``--check``: everything current), 1 when ``--check`` finds stale,
missing or orphaned student notebooks, 2 when a solution notebook is malformed (unmatched
markers, a solution region in a cell not marked as an nbgrader solution cell).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path
import sys

import nbformat

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "notebooks" / "exercises" / "solutions"
STUDENT = ROOT / "notebooks" / "exercises" / "student"

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
#: the code stub; notebooks/exercises/nbgrader_config.py gives nbgrader the same one
CODE_STUB = ("# YOUR CODE HERE", "...")
BEGIN_HIDDEN = "### BEGIN HIDDEN TESTS"
END_HIDDEN = "### END HIDDEN TESTS"
TEXT_STUB = ("YOUR ANSWER HERE",)
KERNELSPEC = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}


class SolutionError(ValueError):
    """A solution notebook that cannot be turned into a student version."""


def solution_regions(source: str) -> list[tuple[int, int]]:
    """Line spans ``(begin, end)`` (0-based, inclusive) of the solution regions in a cell.

    Raises
    ------
    SolutionError
        On a nested ``BEGIN``, an ``END`` without ``BEGIN`` or a ``BEGIN`` never closed.
    """
    return _marked_regions(source, BEGIN, END)


def _marked_regions(source: str, begin_marker: str, end_marker: str) -> list[tuple[int, int]]:
    """Line spans of the regions between two marker lines (see :func:`solution_regions`)."""
    regions, begin = [], None
    for i, line in enumerate(source.split("\n")):
        marker = line.strip()
        if marker == begin_marker:
            if begin is not None:
                raise SolutionError(f"line {i + 1}: nested {begin_marker!r} (the one on line "
                                    f"{begin + 1} is open)")
            begin = i
        elif marker == end_marker:
            if begin is None:
                raise SolutionError(f"line {i + 1}: {end_marker!r} without {begin_marker!r}")
            regions.append((begin, i))
            begin = None
    if begin is not None:
        raise SolutionError(f"line {begin + 1}: {begin_marker!r} never closed by {end_marker!r}")
    return regions


def clear_solutions(source: str, cell_type: str = "code") -> str:
    """The source with every solution region replaced by nbgrader's stub."""
    lines = source.split("\n")
    stub = CODE_STUB if cell_type == "code" else TEXT_STUB
    out, last = [], 0
    for begin, end in solution_regions(source):
        out.extend(lines[last:begin])
        indent = lines[begin][: len(lines[begin]) - len(lines[begin].lstrip())]
        out.extend(indent + s for s in stub)
        last = end + 1
    out.extend(lines[last:])
    return "\n".join(out)


def clear_hidden_tests(source: str) -> str:
    """The source without its hidden-test regions (the marker lines included).

    Raises
    ------
    SolutionError
        On unmatched or nested hidden-test markers.
    """
    hidden = set()
    for begin, end in _marked_regions(source, BEGIN_HIDDEN, END_HIDDEN):
        hidden.update(range(begin, end + 1))
    return "\n".join(line for i, line in enumerate(source.split("\n")) if i not in hidden)


def is_solution_cell(cell) -> bool:
    """Whether nbgrader metadata marks the cell as a solution cell."""
    return bool(cell.get("metadata", {}).get("nbgrader", {}).get("solution", False))


def student_notebook(solution) -> nbformat.NotebookNode:
    """The student version of one solution notebook (a new notebook; the input is untouched).

    Raises
    ------
    SolutionError
        Naming the cell, when a cell's markers are unmatched or a solution region sits in a
        cell that nbgrader would not accept (not marked ``nbgrader.solution``).
    """
    cells = []
    for index, cell in enumerate(solution.cells):
        where = f"cell {index} (id {cell.get('id', '?')})"
        try:
            regions = solution_regions(cell.source)
            source = clear_hidden_tests(clear_solutions(cell.source, cell.cell_type))
        except SolutionError as err:
            raise SolutionError(f"{where}: {err}") from None
        if regions and not is_solution_cell(cell):
            raise SolutionError(f"{where}: solution region in a cell whose metadata does not "
                                "mark it as an nbgrader solution cell (nbgrader would refuse it)")
        new = nbformat.from_dict({"cell_type": cell.cell_type, "id": cell.get("id"),
                                  "metadata": {}, "source": source})
        if "nbgrader" in cell.metadata:
            new.metadata["nbgrader"] = copy.deepcopy(cell.metadata["nbgrader"])
        if cell.cell_type == "code":
            new.outputs = []
            new.execution_count = None
        elif "attachments" in cell:
            new.attachments = copy.deepcopy(cell.attachments)
        if new.id is None:
            del new["id"]
        cells.append(new)
    nb = nbformat.from_dict({
        "cells": cells,
        "metadata": {"kernelspec": dict(solution.metadata.get("kernelspec", KERNELSPEC))},
        "nbformat": solution.nbformat,
        "nbformat_minor": solution.nbformat_minor,
    })
    nbformat.validate(nb)
    return nb


def render(nb) -> str:
    """Canonical text of a notebook, exactly as :func:`nbformat.write` writes it."""
    text = nbformat.writes(nb)
    return text if text.endswith("\n") else text + "\n"


def expected_student_files(solutions: Path = SOLUTIONS, student: Path = STUDENT) -> dict[Path, str]:
    """``{student path: text}`` for every solution notebook, in name order.

    Raises
    ------
    SolutionError
        Naming the notebook and cell of the first malformed solution.
    """
    out = {}
    for path in sorted(solutions.glob("*.ipynb")):
        try:
            nb = student_notebook(nbformat.read(path, as_version=4))
        except SolutionError as err:
            raise SolutionError(f"{_show(path)}: {err}") from None
        out[student / path.name] = render(nb)
    return out


def stale_files(solutions: Path = SOLUTIONS, student: Path = STUDENT) -> list[tuple[Path, str]]:
    """Student notebooks that differ from what would be generated, with the reason."""
    expected = expected_student_files(solutions, student)
    problems = []
    for path, text in expected.items():
        if not path.exists():
            problems.append((path, "missing"))
        elif path.read_text(encoding="utf-8") != text:
            problems.append((path, "differs from its solution notebook"))
    for path in sorted(student.glob("*.ipynb")):
        if path not in expected:
            problems.append((path, f"has no solution notebook in {_show(solutions)}"))
    return problems


def write_student_files(solutions: Path = SOLUTIONS, student: Path = STUDENT):
    """Write every student notebook whose text changed and delete orphaned ones.

    The student folder is generated: a notebook there without a solution notebook is removed.

    Returns
    -------
    written, removed : list of Path
    """
    expected = expected_student_files(solutions, student)
    written, removed = [], []
    for path, text in expected.items():
        if path.exists() and path.read_text(encoding="utf-8") == text:
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    for path in sorted(student.glob("*.ipynb")):
        if path not in expected:
            path.unlink()
            removed.append(path)
    return written, removed


def _show(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a student notebook is stale")
    parser.add_argument("--solutions", type=Path, default=SOLUTIONS, help="solution notebooks folder")
    parser.add_argument("--student", type=Path, default=STUDENT, help="student notebooks folder")
    args = parser.parse_args(argv)
    try:
        if args.check:
            problems = stale_files(args.solutions, args.student)
            if problems:
                print("stale student notebooks:", file=sys.stderr)
                for path, reason in problems:
                    print(f"  {_show(path)}: {reason}", file=sys.stderr)
                print("regenerate them with: python scripts/make_student_notebooks.py",
                      file=sys.stderr)
                return 1
            n = len(list(args.solutions.glob("*.ipynb")))
            print(f"student notebooks are current ({n} solution notebooks)")
            return 0
        written, removed = write_student_files(args.solutions, args.student)
    except SolutionError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {_show(path)}")
    for path in removed:
        print(f"removed {_show(path)} (no solution notebook)")
    if not written and not removed:
        print("student notebooks already current")
    return 0


if __name__ == "__main__":
    sys.exit(main())
