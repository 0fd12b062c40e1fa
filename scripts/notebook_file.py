"""Writing a generated notebook (scripts/make_notebook07.py, 08 and 09): one place for the
kernel's metadata every notebook of the lab carries (kernel ``python3``)."""

from __future__ import annotations

from pathlib import Path

import nbformat


def write_notebook(cells: list, out: Path, root: Path) -> None:
    """Write ``cells`` as a notebook at ``out`` (kernel ``python3``, no outputs: the refresh
    script executes it) and say so, relative to ``root``."""
    nb = nbformat.v4.new_notebook()
    nb.cells = cells
    nb.metadata = {"kernelspec": {"display_name": "Python 3 (ipykernel)", "language": "python",
                                  "name": "python3"},
                   "language_info": {"name": "python"}}
    nbformat.write(nb, out)
    print(f"wrote {out.relative_to(root)}")
