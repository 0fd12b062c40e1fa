"""Fast path or reference: the one place that decides whether lmcore's kernels are compiled.

Every numba kernel in lmcore sits beside a readable NumPy (or plain Python) version of the
same computation, and the two agree to the bit (tests/test_fast_paths.py). This module owns
the choice between them:

- :func:`njit` is numba's ``njit`` when numba can be imported, and otherwise a decorator that
  returns the function unchanged, so a kernel then runs as the plain Python it is written in
  (the same float64 arithmetic in the same order).
- :class:`Warmup` sends the first calls of a fast path to its readable version (a kernel costs
  0.1-0.6 s to compile on a cold cache) and, without numba, every call.

numba is optional: a browser-only Python (Pyodide, JupyterLite) or a machine without numba
wheels runs lmcore on the readable versions with the same results, only slower (a bundled
episode takes seconds instead of milliseconds). Setting the environment variable
``LMCORE_NO_NUMBA=1`` before lmcore is imported takes that path even where numba is
installed; ``bash run.sh test`` runs the core tests both ways.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["HAVE_NUMBA", "hypot", "njit", "Warmup"]


def _numba_njit():
    """numba's ``njit``, or None when numba cannot be imported or ``LMCORE_NO_NUMBA`` is set."""
    if os.environ.get("LMCORE_NO_NUMBA", "") not in ("", "0"):
        return None
    try:
        from numba import njit
    except ImportError:
        return None
    return njit


_NJIT = _numba_njit()

#: Whether lmcore's kernels are compiled by numba (False: they run as plain Python).
HAVE_NUMBA = _NJIT is not None


if HAVE_NUMBA:
    #: ``sqrt(x*x + y*y)`` as the kernels compute it: numba compiles ``math.hypot`` to the C
    #: library's ``hypot``, which is also NumPy's. (CPython's own ``math.hypot`` is rounded
    #: differently in the last bit, so without numba the kernels call NumPy's.)
    hypot = math.hypot
else:
    def hypot(x: float, y: float) -> float:
        """``sqrt(x*x + y*y)`` by the C library's ``hypot`` (NumPy's), as numba computes it."""
        return float(np.hypot(x, y))


def njit(*args, **options):
    """Compile a kernel with numba's ``njit`` when numba is available, else leave it as it is.

    Used as ``@njit(cache=True, nogil=True)`` (options go to ``numba.njit``) or as a call
    ``njit(cache=True)(function)``, exactly as numba's own.

    Parameters
    ----------
    *args : callable, optional
        The function itself when used as a bare ``@njit``.
    **options
        ``numba.njit`` options (``cache``, ``nogil``, ``error_model``, ...); ignored without
        numba.

    Returns
    -------
    callable
        The compiled dispatcher, or the function unchanged (or a decorator making either).
    """
    if args and callable(args[0]) and len(args) == 1 and not options:
        return _NJIT(args[0]) if HAVE_NUMBA else args[0]
    if HAVE_NUMBA:
        return _NJIT(*args, **options)
    return lambda function: function


class Warmup:
    """How many more calls of one fast path take its readable version before its kernel.

    A numba kernel costs 0.1-0.6 s to compile on a cold cache, the time of hundreds of calls
    of its NumPy version: so the first ``calls`` calls in a process take the NumPy version
    (the same values to the bit: tests/test_fast_paths.py), and only a process that keeps
    calling compiles the kernel. The first episode after a fresh start then compiles the scan
    alone. Without numba (:data:`HAVE_NUMBA` false) every call takes the readable version,
    which is faster than the kernel run as plain Python.

    ``Warmup.enabled = False`` sends every call to the kernels (tests compare them);
    ``Warmup.restart()`` counts again from the start.

    Parameters
    ----------
    calls : int
        Calls that take the readable version before the kernel.
    """

    enabled = True
    _all: list = []

    def __init__(self, calls: int):
        self.calls = calls
        self.left = calls
        Warmup._all.append(self)

    def __call__(self) -> bool:
        """Whether this call takes the readable (NumPy) version."""
        if not HAVE_NUMBA and Warmup.enabled:
            return True
        if self.left <= 0 or not Warmup.enabled:
            return False
        self.left -= 1
        return True

    @classmethod
    def restart(cls) -> None:
        """Count every warm-up again from the start."""
        for warmup in cls._all:
            warmup.left = warmup.calls
