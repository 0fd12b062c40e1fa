"""The nbgrader round trip of the lab exercises, with a real nbgrader (run by ``bash run.sh test``).

In a temporary course folder (notebooks/exercises/nbgrader_config.py as its configuration):

1. ``nbgrader generate_assignment`` of ``notebooks/exercises/solutions/`` must give, cell for
   cell (type and source), the committed ``notebooks/exercises/student/``;
2. ``nbgrader autograde`` of the students: ``solutions`` must score every point, ``blank``
   (the release version, unanswered) none, and each student of
   tests/exercise_submissions/wrong_answers.json (``slips``, ``shortcuts``, ``swaps``) the
   marks that file expects, self-check by self-check;
3. autograde warns of no changed cell for any of them (the released test cells lack their
   hidden tests, which nbgrader alone would report for every one: nbgrader_config.py's
   ``ReleasedTestCells``), but it does for ``tampered``, the release with one locked test
   cell edited, whose marks are those of ``blank`` (nbgrader grades with its own cell).

Prints the marks table; exit status 1 when a mark or a student notebook is not as expected.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import nbformat

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = ROOT / "notebooks" / "exercises"
SOLUTIONS = EXERCISES / "solutions"
STUDENT = EXERCISES / "student"
CONFIG = EXERCISES / "nbgrader_config.py"
WRONG = ROOT / "tests" / "exercise_submissions" / "wrong_answers.json"
ASSIGNMENT = "dbf-lab"


def _nbgrader(course: Path, *args: str) -> str:
    # nbgrader runs the `alembic` command of its environment: put that environment first
    env = dict(os.environ, PATH=os.pathsep.join([str(Path(sys.executable).parent),
                                                 os.environ.get("PATH", "")]))
    done = subprocess.run([sys.executable, "-m", "nbgrader", *args], cwd=course, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: nbgrader {' '.join(args)} failed:\n{done.stdout}{done.stderr}")
    return done.stdout + done.stderr


def _cells(path: Path) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source) for c in nbformat.read(path, as_version=4).cells]


def _grade_ids(path: Path, key: str) -> list[str]:
    return [c.metadata["nbgrader"]["grade_id"] for c in nbformat.read(path, as_version=4).cells
            if c.metadata.get("nbgrader", {}).get(key)]


def _submit(course: Path, student: str, release: Path, answers: dict | None) -> None:
    """Hand in the release notebooks; with ``answers`` (notebook -> grade_id -> source),
    answer each solution cell with them, or else as the solution notebook does."""
    folder = course / "submitted" / student / ASSIGNMENT
    folder.mkdir(parents=True)
    for path in sorted(release.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        solution = {c.metadata["nbgrader"]["grade_id"]: c.source
                    for c in nbformat.read(SOLUTIONS / path.name, as_version=4).cells
                    if c.metadata.get("nbgrader", {}).get("solution")}
        for cell in nb.cells:
            grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
            if answers is None or grade_id not in solution:
                continue
            given = answers.get(path.stem, {}).get(grade_id)
            cell.source = given if given is not None else "\n".join(
                line for line in solution[grade_id].split("\n")
                if line.strip() not in ("### BEGIN SOLUTION", "### END SOLUTION"))
        nbformat.write(nb, folder / path.name)


def round_trip(work: Path) -> tuple[list[str], dict]:
    """Run the round trip in ``work``; return ``(problems, marks)`` with
    ``marks[student][notebook][test grade_id] = points``."""
    problems = []
    course = work / "course"
    (course / "source" / ASSIGNMENT).mkdir(parents=True)
    shutil.copyfile(CONFIG, course / "nbgrader_config.py")
    for path in sorted(SOLUTIONS.glob("*.ipynb")):
        shutil.copyfile(path, course / "source" / ASSIGNMENT / path.name)
    _nbgrader(course, "db", "assignment", "add", ASSIGNMENT)
    _nbgrader(course, "generate_assignment", ASSIGNMENT, "--force")
    release = course / "release" / ASSIGNMENT

    # 1. the release version is the committed student version
    for path in sorted(SOLUTIONS.glob("*.ipynb")):
        if _cells(release / path.name) != _cells(STUDENT / path.name):
            problems.append(f"nbgrader's release of {path.name} differs from "
                            f"notebooks/exercises/student/{path.name}")

    # 2. the students: solutions, blank and those of wrong_answers.json
    wrong = json.loads(WRONG.read_text(encoding="utf-8"))
    tests = {p.stem: _grade_ids(p, "grade") for p in sorted(SOLUTIONS.glob("*.ipynb"))}
    expected = {"solutions": {nb: {g: 1 for g in ids} for nb, ids in tests.items()},
                "blank": {nb: {g: 0 for g in ids} for nb, ids in tests.items()}}
    folder = course / "submitted" / "solutions" / ASSIGNMENT
    folder.mkdir(parents=True)
    for path in sorted(SOLUTIONS.glob("*.ipynb")):
        shutil.copyfile(path, folder / path.name)
    _submit(course, "blank", release, None)
    for student, spec in wrong.items():
        _submit(course, student, release, spec["answers"])
        expected[student] = {nb: {g: spec["expected"].get(nb, {}).get(g, 1) for g in ids}
                             for nb, ids in tests.items()}
    # a student who edited a locked test cell: nbgrader must still say so
    _submit(course, "tampered", release, None)
    first = sorted((course / "submitted" / "tampered" / ASSIGNMENT).glob("*.ipynb"))[0]
    nb = nbformat.read(first, as_version=4)
    tampered = next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("locked")
                    and c.metadata["nbgrader"].get("grade"))
    tampered.source = "assert True  # edited by the student"
    nbformat.write(nb, first)
    expected["tampered"] = expected["blank"]
    for student in expected:
        log = _nbgrader(course, "autograde", ASSIGNMENT, "--student", student, "--create",
                        "--force")
        changed = [line for line in log.splitlines() if "has changed!" in line]
        want = [tampered.metadata["nbgrader"]["grade_id"]] if student == "tampered" else []
        if [g for g in want if not any(f"cell {g} " in line for line in changed)] \
                or len(changed) != len(want):
            problems.append(f"autograde of {student}: {len(changed)} changed-cell warnings, "
                            f"expected {len(want)}" + (f": {changed[0].strip()}" if changed else ""))

    from nbgrader.api import Gradebook

    marks = {}
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gradebook:
        for student in expected:
            marks[student] = {}
            for nb, ids in tests.items():
                marks[student][nb] = {}
                for grade_id in ids:
                    grade = gradebook.find_grade(grade_id, nb, ASSIGNMENT, student)
                    marks[student][nb][grade_id] = grade.score
                    if grade.score != expected[student][nb][grade_id] * grade.max_score:
                        problems.append(f"{student} / {nb} / {grade_id}: {grade.score} points, "
                                        f"expected {expected[student][nb][grade_id]}")
    return problems, marks


def table(marks: dict) -> str:
    """The marks per student and notebook, as a plain-text table."""
    students = list(marks)
    notebooks = list(next(iter(marks.values())))
    width = max(len(n) for n in notebooks)
    lines = [f"{'notebook':{width}s}  " + "  ".join(f"{s:>10s}" for s in students)]
    for nb in notebooks:
        lines.append(f"{nb:{width}s}  " + "  ".join(
            f"{sum(marks[s][nb].values()):>5g} / {len(marks[s][nb]):<2d}" for s in students))
    lines.append(f"{'total':{width}s}  " + "  ".join(
        f"{sum(sum(v.values()) for v in marks[s].values()):>5g} / "
        f"{sum(len(v) for v in marks[s].values()):<2d}" for s in students))
    return "\n".join(lines)


def main() -> int:
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lmcore-nbgrader-") as work:
        problems, marks = round_trip(Path(work))
    print(table(marks))
    print(f"nbgrader round trip in {time.perf_counter() - start:.0f} s: "
          f"{len(problems)} problems")
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
