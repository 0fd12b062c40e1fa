"""Hide numba from this interpreter: put this folder first on PYTHONPATH.

Used by tests/test_no_numba.py (and ``bash run.sh test``) to run the core tests as on a
machine, or a browser-only Python, where numba cannot be installed: ``import numba`` raises
ImportError exactly as it does there.
"""

import sys


class _NoNumba:
    """A meta-path finder that refuses numba and llvmlite."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("numba", "llvmlite"):
            raise ImportError(f"No module named {name!r} (hidden by tests/no_numba)")
        return None


sys.meta_path.insert(0, _NoNumba())
