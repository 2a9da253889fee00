"""Files: the results store (``results.jsonl``), atomic writes, the folder lock, the manifest.

Owns everything written to or read from disk as records: :mod:`~leaderboard.storage.store`
(append, resume, keys), :mod:`~leaderboard.storage.files` (atomic replacement and the lock
of an output folder) and :mod:`~leaderboard.storage.manifest` (``study.json``).

May import: the foundation modules only.
"""
