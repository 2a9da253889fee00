"""Running a plan of episodes: local worker processes or Ray, nothing else.

Owns :func:`~leaderboard.execution.parallel.run_sweep` (resume from the store, run what is
missing, collect failures), its :class:`~leaderboard.execution.workers.WorkerPool` and its
progress bar (:mod:`~leaderboard.execution.progress`).

May import: :mod:`leaderboard.evaluation`, :mod:`leaderboard.storage`,
:mod:`leaderboard.sandbox` and the foundation modules.
"""
