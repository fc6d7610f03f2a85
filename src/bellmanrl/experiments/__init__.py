"""Experiments at scale: hyperparameter tuning, multi-seed comparisons, local or Ray backends.

- :mod:`~bellmanrl.experiments.objectives` -- how an algorithm, an environment and parameters
  become one number per seed (exact greedy-policy value where a model exists);
- :mod:`~bellmanrl.experiments.spaces` -- search spaces from TOML, defaults per algorithm;
- :mod:`~bellmanrl.experiments.tune` -- Optuna studies (TPE, median pruning, SQLite or
  PostgreSQL storage, resume), behind ``bellmanrl tune``;
- :mod:`~bellmanrl.experiments.compare` -- algorithms x seeds with 95% intervals, behind
  ``bellmanrl compare``;
- :mod:`~bellmanrl.experiments.backends` -- in-process, local processes, Ray tasks;
- :mod:`~bellmanrl.experiments.results` -- the run folder: settings, CSV, figures, summary.

Intervals and moving averages are :mod:`bellmanrl.stats` (every layer uses them).

Importing this package imports none of Optuna, Ray or the learners; each module does when used.
"""
