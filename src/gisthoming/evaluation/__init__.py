"""Evaluation of place recognition along a taught route (``gisthoming evaluate ...``).

* :mod:`~gisthoming.evaluation.metrics` -- Recall@1, frame errors, segment statistics (pure).
* :mod:`~gisthoming.evaluation.groundtruth` -- the ground-truth CSV (and the ``same`` mode).
* :mod:`~gisthoming.evaluation.baselines` -- the SeqSLAM-style thumbnail SAD baseline.
* :mod:`~gisthoming.evaluation.localization` -- every method on one reference/query pair.
* :mod:`~gisthoming.evaluation.plots` -- the figure (needs matplotlib: ``gisthoming[plots]``).
* :mod:`~gisthoming.evaluation.cli` -- ``gisthoming evaluate localization``.

Nothing is imported here, so that the main command line can add ``evaluate`` without loading
the evaluation code; import the submodules.
"""
