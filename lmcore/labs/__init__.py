"""What people look at: the drawing helpers (:mod:`lmcore.labs.plotting`, no widgets), the
paper's Table 1 and figures (:mod:`lmcore.labs.paper`), the exercises' self-checks and the
ipywidgets labs of the notebooks (:mod:`lmcore.labs.widgets`, imported by notebooks only)."""
