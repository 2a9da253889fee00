"""The studies: one module per study behind the :class:`~leaderboard.studies.base.Study` protocol.

Each study builds its plan of cells from its arguments, runs it through
:mod:`leaderboard.execution` and writes its tables and figures through
:mod:`leaderboard.reports`: the paper's (:mod:`~leaderboard.studies.paper`, grids in
:mod:`~leaderboard.studies.sweeps` and :mod:`~leaderboard.studies.presets`), the tensor
benchmark, the swarm-scale preset, latency, verify, the ablation and the training budget.

May import: :mod:`leaderboard.execution`, :mod:`leaderboard.reports` and everything below them.
"""
