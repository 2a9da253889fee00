"""Running third-party code: policy factories, the observation-only view, policy hosts.

Owns turning a policy name (built-in or ``module:factory``) into a policy
(:mod:`~leaderboard.sandbox.factories`, with its fingerprint), the
:class:`~leaderboard.sandbox.view.PolicyEnvView` a factory gets instead of the env, and the
process a third-party policy runs in, under a deadline (:mod:`~leaderboard.sandbox.host`).

May import: :mod:`leaderboard.methods` and the other foundation modules, and ``spin_*``.
"""
