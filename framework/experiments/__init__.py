"""Reproduction of the paper's experiments (SPEC section 9), one module per experiment.

* :mod:`framework.experiments.stats` - significance tests, effect sizes, bootstrap CIs, plateaus.
* :mod:`framework.experiments.plots` - box plots, learning curves, horizon comparison (PNG).
* :mod:`framework.experiments.runner` - independent units through joblib (loky, threading,
  Dask), cached per unit in the output folder so an interrupted run resumes.
* :mod:`framework.experiments.common` - the shared prerequisites: base dataset, split, models.
* :mod:`framework.experiments.compare` - Tables 2-5 (models x outlier removal, held-out F1).
* :mod:`framework.experiments.evaluate` - Fig. 5 (reward per simulated experiment, MPC).
* :mod:`framework.experiments.timing` - Fig. 6 (time of ``adaptive_decision``).
* :mod:`framework.experiments.adapt` - Fig. 7 (personalisation over 50 talks).
* :mod:`framework.experiments.horizon` - prediction horizons 1-3 (beyond the paper).
* :mod:`framework.experiments.rl` - a reinforcement-learning learner on the Gymnasium env.
* :mod:`framework.experiments.report` - ``report.md`` with the paper's claims and verdicts.
"""
