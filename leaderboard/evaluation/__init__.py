"""One episode and its numbers: the evaluator every policy goes through.

Owns the episode spec, the evaluator (:mod:`~leaderboard.evaluation.evaluate`: build the
env, run the policy, score the ground truth), the metrics of a state
(:mod:`~leaderboard.evaluation.metrics`) and of an episode
(:mod:`~leaderboard.evaluation.episode_metrics`), the collision-safety metrics, the record
checks, what the leaderboard asks of a scenario, the arena sizes and the recorded starts.

May import: :mod:`leaderboard.sandbox`, the foundation modules, ``spin_*``.
"""
