"""Studies as one command: each runs many evaluations (or trainings) and writes tables and figures.

- :mod:`imubench.studies.perturb`: graded perturbation levels and the perturbed view of a dataset
  (the readings a :class:`~imubench.envs.TrialEnv` emits through the perturbation wrappers).
- :mod:`imubench.studies.robustness`: every registered estimator on the test split under those levels
  (``imubench study robustness``); the harness's backends run the jobs.
- :mod:`imubench.studies.board`: the robustness section of the leaderboard (JSON files + markdown).
"""
