"""Analysis above the factory: offline replay of a run log through the observer and estimator
(``offline``), sweeps of many trials on Dask (``sweep``: spec and running; ``results``: the results
file; ``report``: its tables and plots), the paper's tables and parameter studies through the sweep
engine (``experiments``), the realistic-hand figures (``realistic``), and the figures (``plots``).

Imports: ``systems``, the top-level ``scenario``, ``station``, ``trials`` and ``runlog``; never the
command line.
"""
