"""Tables, figures, statistics reports and the static site, from records only.

Owns the paper's tables and the other studies' (:mod:`~leaderboard.reports.tables`), their
files (:mod:`~leaderboard.reports.table_files`), the figures, the probability of
improvement and performance profiles, the swarm-scale report and the web leaderboard. A
report reads records; it never runs an episode.

May import: :mod:`leaderboard.evaluation`, :mod:`leaderboard.storage`,
:mod:`leaderboard.sandbox` and the foundation modules.
"""
