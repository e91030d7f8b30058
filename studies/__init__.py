"""Studies and document generators: the commands that regenerate the project's reports from simulations.

This folder is not installed with ``swarm_env``: run its modules from the repository root of a source checkout,
e.g. ``python -m studies.reproduce``. Each module's docstring gives its command and the files it writes; the
Markdown reports are filled from the templates in ``studies/templates/``.

- ``reproduce``: the paper's Section 4 experiment (Figs. 9 and 10), ``docs/reproduction.md``.
- ``claims_numbers``: the numbers behind the paper's claims, ``docs/claims_numbers.md``.
- ``continuous_time``: Algorithm 1 as the tick shrinks, ``docs/continuous_time.md``.
- ``bound_report``: the oracle against the clock-aware bound, quoted in ``docs/benchmark.md``.
- ``agreement``: kinematic against pymunk backend, quoted in ``docs/physics.md``.
- ``transport``: form, grip and carry episodes on the pymunk backend, quoted in ``docs/physics.md``.
- ``records_dump``: the records of policies x scenarios as JSON, to check that a refactor changes no record.
- ``tune_baselines``: the consensus rules' parameters tuned per track on a train split (optuna), written to
  ``baselines/tuned/``.
- ``power_table``: episodes per task for suite v2 (power for a 5 % gain) and the formation-score table, quoted in
  ``docs/benchmark.md``.
- ``theta_probe``: the v2 resilience track's theta on the train split, quoted in ``docs/benchmark.md``.
"""
