"""lmcore: can an APF-driven ground vehicle see a local minimum coming?

A small library implementing Lee, Jo, Robert and Tilbury (2025), *Local Minima Prediction
using Dynamic Bayesian Filtering for UGV Navigation in Unstructured Environments*, with the
two comparison methods, a simulator and scenario files. See ``docs/architecture.md``.
"""

__version__ = "0.1.0"
