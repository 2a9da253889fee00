"""Running third-party code: policy factories, the observation-only view, policy hosts, their confinement.

Owns turning a policy name (built-in or ``module:factory``) into a policy
(:mod:`~leaderboard.sandbox.factories`, with its fingerprint and the file checks), the
:class:`~leaderboard.sandbox.view.PolicyEnvView` a factory gets instead of the env, the
process a third-party policy runs in, under a deadline (:mod:`~leaderboard.sandbox.host`,
its replies in :mod:`~leaderboard.sandbox.wire`), that process's limits and kernel
confinement (:mod:`~leaderboard.sandbox.confine`, :mod:`~leaderboard.sandbox.landlock`) and
the seed a policy's ``reset`` gets (:mod:`~leaderboard.sandbox.seeds`).

May import: :mod:`leaderboard.methods` and the other foundation modules, and ``spin_*``.
"""
