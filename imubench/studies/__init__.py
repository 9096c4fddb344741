"""Studies as one command: each runs many evaluations (or trainings) and writes tables and figures.

- :mod:`imubench.studies.suite`: every registered baseline on both synthetic datasets, written to the board
  (``imubench run-baselines``).
- :mod:`imubench.studies.reproduce`, :mod:`imubench.studies.reproduce_nn`: the paper's classical and NN tables
  beside ours (``imubench reproduce``).
- :mod:`imubench.studies.tune`: trial-agnostic grid tuning on train/val (``imubench tune``).
- :mod:`imubench.studies.perturb`: graded perturbation levels and the perturbed view of a dataset
  (the readings a :class:`~imubench.envs.TrialEnv` emits through the perturbation wrappers).
- :mod:`imubench.studies.robustness`: every registered estimator on the test split under those levels
  (``imubench study robustness``); the harness's :func:`~imubench.harness.run_calls` runs the jobs.
- :mod:`imubench.studies.board`: the robustness records written onto a leaderboard.
- :mod:`imubench.studies.ablations`, :mod:`imubench.studies.paper_ablations`: the paper's ablation study.
"""
