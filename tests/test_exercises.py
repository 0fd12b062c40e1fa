"""The lab exercises: solution notebooks (nbgrader style) and the generated student versions.

nbval runs on the solution notebooks only (CI: ``pytest --nbval notebooks/exercises/solutions
--nbval-sanitize-with tests/nbval_sanitize.cfg``); the student versions have no outputs.
These tests check what nbval cannot: that the student versions are current, hold no
solution code and no hidden test, and run to their end unanswered (every self-check says
"not answered yet" and nothing raises), and that the solution notebooks are committed
executed, so that nbval has outputs to compare; and that on every wrong answer of
tests/exercise_submissions/ the visible self-check and the graded cell (hidden tests
included) agree, every graded assert saying why it fails. The nbgrader round trip itself
(scripts/grade_exercises.py) runs in ``bash run.sh test``.
"""

from __future__ import annotations

import ast
import json
import importlib.util
from pathlib import Path
import re
import shutil

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "make_student_notebooks.py"
SOLUTIONS = ROOT / "notebooks" / "exercises" / "solutions"
STUDENT = ROOT / "notebooks" / "exercises" / "student"
KERNELSPEC = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}
#: The student notebooks executed end to end (two keep the suite fast; they have top-level
#: answer stubs and stubs inside functions).
EXECUTED = ["ex01-at-and-lt-by-hand.ipynb", "ex02-correction-and-normalisation.ipynb"]
FIGURE_MIMES = {"application/vnd.jupyter.widget-view+json", "image/png", "image/svg+xml"}


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_student_notebooks", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _load_generator()
SOLUTION_FILES = sorted(SOLUTIONS.glob("*.ipynb"))
STUDENT_FILES = sorted(STUDENT.glob("*.ipynb"))


def _read(path: Path):
    return nbformat.read(path, as_version=4)


def _answer_cells(nb):
    return [(i, c) for i, c in enumerate(nb.cells) if gen.is_solution_cell(c)]


def test_the_five_exercises_exist():
    names = [p.name for p in SOLUTION_FILES]
    for prefix in ("ex01-", "ex02-", "ex03-", "ex04-", "ex05-"):
        assert any(n.startswith(prefix) for n in names), f"no {prefix}*.ipynb in {SOLUTIONS}"
    assert [p.name for p in STUDENT_FILES] == names


# --------------------------------------------------------------------------- (a) current
def test_student_notebooks_are_current():
    stale = gen.stale_files()
    assert not stale, "stale student notebooks (run python scripts/make_student_notebooks.py): " + \
        "; ".join(f"{p.name}: {why}" for p, why in stale)


def test_check_mode_names_the_stale_file(tmp_path, capsys):
    solutions, student = tmp_path / "solutions", tmp_path / "student"
    shutil.copytree(SOLUTIONS, solutions)
    assert gen.main(["--solutions", str(solutions), "--student", str(student)]) == 0
    before = {p.name: p.read_bytes() for p in student.glob("*.ipynb")}
    # generating again is byte-identical
    assert gen.main(["--solutions", str(solutions), "--student", str(student)]) == 0
    assert {p.name: p.read_bytes() for p in student.glob("*.ipynb")} == before
    assert gen.main(["--check", "--solutions", str(solutions), "--student", str(student)]) == 0

    victim = sorted(student.glob("*.ipynb"))[1]
    victim.write_text(victim.read_text().replace("YOUR CODE HERE", "my answer", 1))
    (student / "ex99-orphan.ipynb").write_text("{}")
    capsys.readouterr()
    assert gen.main(["--check", "--solutions", str(solutions), "--student", str(student)]) == 1
    err = capsys.readouterr().err
    assert victim.name in err and "differs" in err
    assert "ex99-orphan.ipynb" in err and "no solution notebook" in err
    assert sorted(SOLUTIONS.glob("*.ipynb"))[0].name not in err  # only the stale ones are named


# --------------------------------------------------------------------------- (b) markers
@pytest.mark.parametrize("path", SOLUTION_FILES, ids=lambda p: p.name)
def test_solution_markers_match(path):
    nb = _read(path)
    answers = _answer_cells(nb)
    assert answers, f"{path.name} has no nbgrader solution cell"
    for index, cell in enumerate(nb.cells):
        regions = gen.solution_regions(cell.source)  # raises on unmatched markers
        if gen.is_solution_cell(cell):
            assert regions, f"{path.name} cell {index} is a solution cell without a solution region"
        else:
            assert not regions, f"{path.name} cell {index}: solution region in a non-solution cell"
    grade_ids = [c.metadata["nbgrader"]["grade_id"] for c in nb.cells if "nbgrader" in c.metadata]
    assert len(grade_ids) == len(set(grade_ids)), f"{path.name}: duplicate nbgrader grade_id"
    assert all(re.fullmatch(r"[A-Za-z0-9_\-]+", g) for g in grade_ids)
    for index, cell in answers:
        later = [c for c in nb.cells[index + 1:] if c.metadata.get("nbgrader", {}).get("grade")]
        assert later, f"{path.name} cell {index}: no self-check (grade) cell after the answer"


def _solution_lines(cell) -> set[str]:
    """Code lines of a cell's solution regions that do not also occur outside them."""
    lines = cell.source.split("\n")
    inside = set()
    for begin, end in gen.solution_regions(cell.source):
        inside.update(range(begin + 1, end))
    outside = {lines[i].strip() for i in range(len(lines)) if i not in inside}
    return {lines[i].strip() for i in inside
            if lines[i].strip() and not lines[i].strip().startswith("#")} - outside


@pytest.mark.parametrize("path", SOLUTION_FILES, ids=lambda p: p.name)
def test_student_notebook_has_no_solution_left(path):
    solution, student = _read(path), _read(STUDENT / path.name)
    assert student.metadata == {"kernelspec": KERNELSPEC}
    assert [c.get("id") for c in student.cells] == [c.get("id") for c in solution.cells]
    for sol_cell, stu_cell in zip(solution.cells, student.cells):
        assert gen.BEGIN not in stu_cell.source and gen.END not in stu_cell.source
        assert gen.BEGIN_HIDDEN not in stu_cell.source and gen.END_HIDDEN not in stu_cell.source
        assert "NotImplementedError" not in stu_cell.source  # the stub never raises
        if stu_cell.cell_type == "code":
            assert stu_cell.outputs == [] and stu_cell.execution_count is None
        if gen.is_solution_cell(sol_cell):
            assert "# YOUR CODE HERE" in stu_cell.source
            student_lines = {line.strip() for line in stu_cell.source.split("\n")}
            left = _solution_lines(sol_cell) & student_lines
            assert not left, f"{path.name} cell {sol_cell.id}: solution code left: {sorted(left)}"
        else:
            assert stu_cell.source == gen.clear_hidden_tests(sol_cell.source)


def test_clear_solutions_follows_nbgrader():
    source = "def f(x):\n    ### BEGIN SOLUTION\n    return x\n    ### END SOLUTION\ny = 1"
    assert gen.clear_solutions(source) == "def f(x):\n    # YOUR CODE HERE\n    ...\ny = 1"
    assert gen.clear_solutions("### BEGIN SOLUTION\nIt is 4.\n### END SOLUTION", "markdown") == \
        "YOUR ANSWER HERE"
    for bad in ("### BEGIN SOLUTION\nx = 1", "x = 1\n### END SOLUTION",
                "### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION"):
        with pytest.raises(gen.SolutionError):
            gen.solution_regions(bad)
    assert gen.clear_hidden_tests("a\n    ### BEGIN HIDDEN TESTS\n    b\n    ### END HIDDEN TESTS\nc") \
        == "a\nc"
    for bad in ("### BEGIN HIDDEN TESTS\nx", "x\n### END HIDDEN TESTS",
                "### BEGIN HIDDEN TESTS\n### BEGIN HIDDEN TESTS\n### END HIDDEN TESTS"):
        with pytest.raises(gen.SolutionError):
            gen.clear_hidden_tests(bad)
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("### BEGIN SOLUTION\nx = 1\n"
                                                                   "### END SOLUTION")])
    with pytest.raises(gen.SolutionError, match="not mark it as an nbgrader solution cell"):
        gen.student_notebook(nb)


# --------------------------------------------------------------------------- (c) execution
def _assigned_names(source: str) -> set[str]:
    """Names a cell binds (assignments, loop targets, defs, imports); magics are skipped."""
    code = "\n".join(line for line in source.split("\n") if not line.lstrip().startswith("%"))
    names = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


@pytest.mark.parametrize("name", EXECUTED)
def test_unanswered_student_notebook_runs_to_its_end(name, monkeypatch):
    from nbclient import NotebookClient

    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    solution, student = _read(SOLUTIONS / name), _read(STUDENT / name)
    # allow_errors=False: the first error would stop the run, as Run All stops in JupyterLab
    NotebookClient(student, timeout=180, kernel_name="python3", allow_errors=False,
                   resources={"metadata": {"path": str(STUDENT)}}).execute()
    checks = [i for i, c in enumerate(solution.cells) if c.metadata.get("nbgrader", {}).get("grade")]
    for i in checks:
        text = "".join(o.get("text", "") for o in student.cells[i].outputs if o.output_type == "stream")
        assert "not answered yet" in text or "not right yet" in text or "raised" in text, \
            f"{name} cell {i}: the self-check of an unanswered question printed {text!r}"
        assert "correct" not in text, f"{name} cell {i}: an unanswered question passes: {text!r}"
    # the cells that set up the later questions ran (their printed lines are the solution's)
    for sol_cell, stu_cell in zip(solution.cells, student.cells):
        if sol_cell.cell_type == "code" and "nbgrader" not in sol_cell.metadata \
                and "# NBVAL_IGNORE_OUTPUT" not in sol_cell.source and sol_cell.outputs:
            text = lambda c: "".join(o.get("text", "") for o in c.outputs if o.output_type == "stream")
            if text(sol_cell) and not any(n in sol_cell.source for n in _answer_names(solution)):
                assert text(stu_cell) == text(sol_cell), f"{name} {sol_cell.id}: set-up output differs"


def _answer_names(nb) -> set[str]:
    names = set()
    for _, cell in _answer_cells(nb):
        names |= _assigned_names(cell.source)
    return names


# --------------------------------------------------------------------------- (d) committed
@pytest.mark.parametrize("path", SOLUTION_FILES, ids=lambda p: p.name)
def test_solution_notebook_is_committed_executed(path):
    nb = _read(path)
    assert nb.metadata.get("kernelspec") == KERNELSPEC
    assert "widgets" not in nb.metadata, f"{path.name}: saved widget state (metadata.widgets)"
    code_cells = [c for c in nb.cells if c.cell_type == "code"]
    assert re.fullmatch(r"%matplotlib (widget|inline)", code_cells[0].source.split("\n")[0])
    # run top to bottom on one kernel: nbval compares nothing in a cell never run
    assert [c.execution_count for c in code_cells] == list(range(1, len(code_cells) + 1)), \
        f"{path.name}: not executed top to bottom (jupyter nbconvert --execute --inplace)"
    for cell in code_cells:
        assert not any(o.output_type == "error" for o in cell.outputs), f"{path.name} {cell.id}"
        assert "execution" not in cell.metadata, f"{path.name} {cell.id}: timing metadata"
        shows_figure = any(FIGURE_MIMES & set(o.get("data", {})) for o in cell.outputs)
        if shows_figure:
            assert "# NBVAL_IGNORE_OUTPUT" in cell.source, f"{path.name} {cell.id}: figure cell"


# --------------------------------------------------------------------------- (e) self-check = grade
WRONG = ROOT / "tests" / "exercise_submissions" / "wrong_answers.json"
_WRONG = json.loads(WRONG.read_text(encoding="utf-8"))
#: (student, notebook) for every notebook a wrong submission answers differently
WRONG_CASES = [(student, nb) for student, spec in _WRONG.items() for nb in spec["answers"]]
_NOT_PASSED = ("not right yet", "not answered yet", "raised")


def _stream(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _solution_source(source: str) -> str:
    """A solution cell as the solutions student hands it in: without the marker lines."""
    return "\n".join(line for line in source.split("\n")
                     if line.strip() not in (gen.BEGIN, gen.END))


@pytest.mark.parametrize("student,name", WRONG_CASES, ids=lambda v: v)
def test_self_check_agrees_with_hidden_test(student, name, monkeypatch):
    """Each wrong answer of tests/exercise_submissions/: the visible self-check (as the student
    runs it) passes exactly when the graded cell, hidden tests included, passes under nbgrader;
    a graded cell that fails says why in a sentence (an assert with a message)."""
    from nbclient import NotebookClient

    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    spec = _WRONG[student]
    solution = _read(SOLUTIONS / f"{name}.ipynb")
    new = nbformat.v4.new_code_cell
    cells, checks = [], []
    for cell in solution.cells:
        meta = cell.metadata.get("nbgrader", {})
        if cell.cell_type != "code" or cell.source.startswith("# NBVAL_IGNORE_OUTPUT"):
            continue  # figures: nothing later depends on them
        if gen.is_solution_cell(cell):
            given = spec["answers"][name].get(meta["grade_id"])
            cells.append(new(given if given is not None else _solution_source(cell.source)))
        elif meta.get("grade"):
            cells.append(new("import os as _os\n_os.environ.pop('NBGRADER_EXECUTION', None)"))
            cells.append(new(gen.clear_hidden_tests(cell.source)))          # the student's run
            cells.append(new("_os.environ['NBGRADER_EXECUTION'] = 'autograde'"))
            cells.append(new(cell.source))                                  # nbgrader's run
            cells.append(new("_os.environ.pop('NBGRADER_EXECUTION', None)"))
            checks.append((meta["grade_id"], len(cells) - 4, len(cells) - 2))
        else:
            cells.append(new(cell.source))
    nb = nbformat.v4.new_notebook(cells=cells, metadata=solution.metadata)
    NotebookClient(nb, timeout=300, kernel_name="python3", allow_errors=True,
                   resources={"metadata": {"path": str(SOLUTIONS)}}).execute()
    expected = spec["expected"].get(name, {})
    for grade_id, visible, graded in checks:
        text = _stream(nb.cells[visible])
        seen_pass = "correct" in text and not any(s in text for s in _NOT_PASSED)
        errors = [o for o in nb.cells[graded].outputs if o.output_type == "error"]
        graded_pass = not errors
        assert seen_pass == graded_pass, (
            f"{student} / {name} / {grade_id}: the self-check says {text.strip()!r} but under "
            f"nbgrader the cell {'passes' if graded_pass else 'fails: ' + errors[0].ename + ': ' + errors[0].evalue}")
        assert graded_pass == bool(expected.get(grade_id, 1)), \
            f"{student} / {name} / {grade_id}: {'passes' if graded_pass else 'fails'}, " \
            f"wrong_answers.json expects {expected.get(grade_id, 1)}"
        for error in errors:
            if error.ename == "AssertionError":
                assert len(error.evalue.split()) >= 5, \
                    f"{student} / {name} / {grade_id}: a bare assert fails the grade ({error.evalue!r})"


@pytest.mark.parametrize("path", SOLUTION_FILES, ids=lambda p: p.name)
def test_every_graded_assert_says_why(path):
    """No bare ``assert`` in a self-check or hidden test: a failure reads as a sentence."""
    for cell in _read(path).cells:
        if not cell.metadata.get("nbgrader", {}).get("grade"):
            continue
        for node in ast.walk(ast.parse(cell.source)):
            if isinstance(node, ast.Assert):
                assert isinstance(node.msg, (ast.Constant, ast.JoinedStr, ast.BinOp, ast.IfExp)), \
                    f"{path.name} {cell.metadata['nbgrader']['grade_id']} line {node.lineno}: " \
                    "an assert without a sentence as its message"
