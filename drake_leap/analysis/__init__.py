"""Analysis above the factory: offline replay of a run log through the observer and estimator
(``offline``), the paper's tables and parameter studies (``experiments``), and the figures
(``plots``).

Imports: ``systems``, the top-level ``scenario``, ``station``, ``trials`` and ``runlog``; never the
command line.
"""
