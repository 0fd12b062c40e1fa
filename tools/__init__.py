"""Developer tooling beside the package (not part of lmcore): the speed bench and the
browser harness. Run from a checkout: ``bash run.sh bench`` and ``tests/browser``."""
