"""The evaluator: every policy, built-in or third-party, is scored by this one module.

An episode is a pure function of its :class:`EpisodeSpec`: the env is built and reset from
the spec's seed (so every policy sees the same start, targets and observation noise), the
policy is reset with a seed derived from it and the policy's name
(:func:`leaderboard.sandbox.seeds.policy_seed`: never the env's seed, which would let it rebuild
the episode), and the metrics (docs/leaderboard.md) are computed from the env's
ground truth (``env.unwrapped.positions`` / ``targets``), never from the possibly noisy
observations the policy acted on.

Per-episode record (one JSON object in ``results.jsonl``):

- key fields: ``scenario``, ``policy``, ``n_agents``, ``seed``, ``steps``, ``noise_sigma``,
  ``dropout_rate``, ``coupling`` (SPIN only), ``variant`` (non-default options, else null),
  ``starts`` (the label of a recorded start set, :mod:`leaderboard.evaluation.starts`, else null; then
  ``seed`` is the trial index and ``start`` holds the trial and the recorder's seed);
- metrics, top level (so that :func:`leaderboard.reports.table_files.summarize` aggregates them):
  ``initial``/``final`` task metric (the scenario's ``task_metric``), ``improvement``
  (``initial − final``, or ``final − initial`` where the metric's direction is ``"max"``, as
  Coverage's), ``p90``/``mad`` of the final per-agent distances to the nearest target point
  (``task_distances``), ``path_length``, ``policy_entropy`` (mean over the T steps
  of the per-step mean over agents), ``policy_entropy_final`` (last step only: the
  prototype's and the paper's "Policy Ent."), ``spatial_entropy``, ``voronoi_variance``,
  ``lloyd_cost``, ``coverage_ratio``, ``min_distance`` and ``overlaps`` (final state),
  ``lloyd_cost_initial`` (the start's Lloyd cost, for Coverage's "better than the start"),
  ``min_distance_episode`` (over all T + 1 states), ``overlaps_episode`` (overlapping pairs
  summed over the T + 1 states), the collision-safety metrics of :mod:`leaderboard.evaluation.safety`
  over the T post-step states (``overlap_events``, ``overlap_fraction``, ``min_separation``,
  ``wall_contacts``), ``steps_to_90``, ``clique_count_final``,
  ``clique_size_final`` and, where the targets are goals (``target_kind == "goal"``, as in
  MultiGoal), ``goal_balance`` (agents per goal);
- ``traces``: per-state ``task``, ``clique_count``, ``clique_size`` (length T + 1), per-step
  ``policy_entropy`` (length T), ``final_positions`` and ``final_targets``;
- ``timing``: wall-clock seconds (kept apart: they are the only fields that differ between
  two runs of the same spec);
- ``version`` and ``git_revision`` of the code that produced it, and the ``fingerprint`` of
  the policy (:func:`leaderboard.sandbox.factories.policy_fingerprint`, or the source hash of a
  third-party module): a rerun reuses a record only while its fingerprint is current.

Every policy gets the env's observation-only view (:mod:`leaderboard.sandbox.view`), never the env;
a third-party policy runs in a process of its own (:mod:`leaderboard.sandbox.host`) and sees only
its observations, under a deadline.

Cliques are computed for every policy alike, from the true positions, with SPIN's own
topology (:func:`spin_policies.topology.build_topology`: radius graph R = 15, ``k_max = 8``
nearest kept, mutual edges only, maximal cliques, an isolated agent is a clique of one).
"""

from __future__ import annotations

import functools
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import spin_envs
from leaderboard.evaluation import metrics as M
from leaderboard.evaluation import safety
from leaderboard.evaluation.episode_metrics import DISTRIBUTION_TOL, step_entropy  # noqa: F401  (re-exported)
from leaderboard.evaluation.episode_spec import EpisodeSpec
from leaderboard.evaluation.records import RECORD_METRICS, record_problem  # re-exported: the evaluator's contract
from leaderboard.evaluation.scenarios import resolve
from leaderboard.evaluation.starts import RecordedStart
from leaderboard.evaluation.survivors import fault_fields, hold_still, survivor_series, whole_swarm
from leaderboard.sandbox.confine import PolicyLimits
from leaderboard.sandbox.factories import PolicyError, build_policy, check_actions, is_third_party, policy_fingerprint
from leaderboard.sandbox.host import Deadline, PolicyHost, RemotePolicy, host_for
from leaderboard.sandbox.seeds import PUBLIC_KEY, policy_seed
from leaderboard.sandbox.view import EnvDescription
from spin_envs.config import WorldConfig
from spin_policies.topology import build_topology

__all__ = [
    "RECORD_METRICS",
    "EpisodeSpec",
    "PolicyError",
    "evaluate",
    "provenance",
    "record_problem",
    "rollout",
    "run_episode",
    "score",
]


@dataclass
class Rollout:
    """Ground-truth arrays of one episode.

    Attributes:
        positions: ``(T + 1, N, 2)`` true positions before each step and at the end.
        targets: ``(T + 1, M, 2)`` true targets at the same times.
        entropies: ``(T,)`` mean policy entropy over agents at each step (nats).
        act_seconds: ``(T,)`` wall time of each ``policy.act`` call.
        env_seconds: ``(T,)`` wall time of each ``env.step`` call.
        act_cpu_seconds: ``(T,)`` CPU time of the process during each ``policy.act`` call
            (robust to other load on the machine; ``None``: not measured).
        env_cpu_seconds: ``(T,)`` CPU time of each ``env.step`` call.
        alive: ``(T + 1, N)`` True for the agents alive at each state, under attrition only
            (:mod:`leaderboard.evaluation.survivors`).
    """

    positions: NDArray[np.float64]
    targets: NDArray[np.float64]
    entropies: NDArray[np.float64]
    act_seconds: NDArray[np.float64] = field(repr=False)
    env_seconds: NDArray[np.float64] = field(repr=False)
    act_cpu_seconds: NDArray[np.float64] | None = field(default=None, repr=False)
    env_cpu_seconds: NDArray[np.float64] | None = field(default=None, repr=False)
    alive: NDArray[np.bool_] | None = field(default=None, repr=False)


def rollout(
    env: Any,
    policy: Any,
    seed: int,
    steps: int | None = None,
    who: str = "policy",
    options: Mapping[str, Any] | None = None,
    seed_key: bytes = PUBLIC_KEY,
) -> Rollout:
    """Roll ``policy`` through ``env`` for one episode and record the ground truth.

    Args:
        env: A spin_envs parallel env (possibly stress-wrapped).
        policy: Anything with ``reset(seed)`` and ``act(obs_dict) -> action dict``.
        seed: Seeds ``env.reset``; ``policy.reset`` gets ``policy_seed(seed, who, seed_key)``
            (:mod:`leaderboard.sandbox.seeds`), so that it cannot rebuild the episode.
        steps: Steps to take (default: the env's horizon).
        who: The policy's name, for error messages.
        options: ``env.reset`` options (a recorded start: ``positions``, ``velocities``,
            ``target_path``); ``None`` for the seeded start.
        seed_key: The key of the policy's seed (``verify`` uses a secret one).

    Raises:
        PolicyError: if the policy returns actions outside the action space.
    """
    base = env.unwrapped
    horizon = base.max_cycles if steps is None else int(steps)
    obs, _ = env.reset(seed=seed, options=None if options is None else dict(options))
    policy.reset(policy_seed(seed, who, seed_key))
    agents = list(base.possible_agents)
    positions, targets = [base.positions], [base.targets]
    entropies, act_s, env_s = np.zeros(horizon), np.zeros(horizon), np.zeros(horizon)
    act_cpu, env_cpu = np.zeros(horizon), np.zeros(horizon)
    alive = [base.alive.copy()] if base.world.faults.attrition_rate > 0 else None
    for t in range(horizon):
        if alive is not None:  # the failed agents' rows are zeros: the policy is not told
            obs = whole_swarm(obs, agents, base.obs_dim)
        c0, t0 = time.process_time(), time.perf_counter()
        actions = policy.act(obs)
        t1, c1 = time.perf_counter(), time.process_time()
        act_cpu[t] = c1 - c0
        array = check_actions(actions, agents, who)
        entropies[t] = step_entropy(policy, array, who)
        c2, t2 = time.process_time(), time.perf_counter()
        obs, _, _, truncations, _ = env.step(actions)
        env_s[t], act_s[t] = time.perf_counter() - t2, t1 - t0
        env_cpu[t] = time.process_time() - c2
        positions.append(base.positions)
        targets.append(base.targets)
        if alive is not None:
            alive.append(base.alive.copy())
            if not base.agents:  # every agent has failed: nobody moves for the rest of the episode
                positions, targets, alive = hold_still(positions, targets, alive, horizon)
                break
        if t + 1 < horizon and truncations and all(truncations.values()):
            raise ValueError(f"the env truncated after {t + 1} steps, before steps={horizon}")
    mask = None if alive is None else np.stack(alive)
    return Rollout(np.stack(positions), np.stack(targets), entropies, act_s, env_s, act_cpu, env_cpu, mask)


def score(
    run: Rollout,
    scenario: M.Scenario,
    arena_size: float = 100.0,
    sense_radius: float = 15.0,
    k_max: int = 8,
    body_radius: float = 2.0,
    config: WorldConfig | None = None,
) -> dict[str, Any]:
    """The metrics (see the module docstring) and the traces from a :class:`Rollout`'s ground truth.

    Args:
        run: The episode's arrays.
        scenario: A registered scenario name or id.
        arena_size: Arena side ``L``.
        sense_radius: Radius of the clique graph and of ``coverage_ratio``.
        k_max: Neighbour cap of the clique graph.
        body_radius: Overlaps count pairs closer than twice this.
        config: The env's config, for the scenario's metric (``None``: its defaults).
    """
    pos, tgt = run.positions, run.targets
    if run.alive is not None and config is not None:
        task = survivor_series(scenario, pos, tgt, run.alive, config)
    else:
        task = M.task_metric_series(scenario, pos, tgt, arena_size, config)
    topologies = [build_topology(p, sense_radius, k_max) for p in pos]
    final_pos, final_tgt = pos[-1], tgt[-1]
    p90, mad = M.p90_and_mad(M.task_distances(scenario, final_pos, final_tgt, config))
    up = M.higher_is_better(scenario)
    min_d = 2.0 * body_radius
    record: dict[str, Any] = {
        "initial": float(task[0]),
        "final": float(task[-1]),
        "improvement": M.improvement(scenario, task[0], task[-1]),
        "p90": p90,
        "mad": mad,
        "path_length": M.path_length(pos),
        "policy_entropy": float(run.entropies.mean()) if run.entropies.size else 0.0,
        "policy_entropy_final": float(run.entropies[-1]) if run.entropies.size else 0.0,
        "spatial_entropy": M.spatial_entropy(final_pos, arena_size),
        "voronoi_variance": M.voronoi_area_variance(final_pos, arena_size),
        "lloyd_cost": M.lloyd_cost(final_pos, arena_size),
        "lloyd_cost_initial": M.lloyd_cost(pos[0], arena_size),
        "coverage_ratio": M.coverage_ratio(final_pos, arena_size, sense_radius),
        "min_distance": M.min_pairwise_distance(final_pos),
        "overlaps": M.overlap_count(final_pos, min_d),
        "min_distance_episode": float(min(M.min_pairwise_distance(p) for p in pos)),
        "overlaps_episode": int(sum(M.overlap_count(p, min_d) for p in pos)),
        "overlap_events": safety.overlap_events(pos, body_radius),
        "overlap_fraction": safety.overlap_fraction(pos, body_radius),
        "min_separation": safety.min_separation(pos),
        "wall_contacts": safety.wall_contacts(pos, arena_size, body_radius),
        "steps_to_90": M.steps_to_fraction(task, 0.9, up),
        "clique_count_final": topologies[-1].count,
        "clique_size_final": topologies[-1].mean_size,
    }
    if run.alive is not None:
        record.update(fault_fields(run.alive))
    if resolve(scenario).target_kind == "goal":
        record["goal_balance"] = M.goal_balance(final_pos, final_tgt).tolist()
    record["traces"] = {
        "task": task.tolist(),
        "clique_count": [t.count for t in topologies],
        "clique_size": [t.mean_size for t in topologies],
        "policy_entropy": run.entropies.tolist(),
        "final_positions": final_pos.tolist(),
        "final_targets": final_tgt.tolist(),
    }
    return record


def _timing(run: Rollout, wall: float) -> dict[str, float]:
    return {
        "wall_s": wall,
        "loop_s": float(run.act_seconds.sum() + run.env_seconds.sum()),
        "controller_step_s": float(run.act_seconds.mean()) if run.act_seconds.size else 0.0,
        "env_step_s": float(run.env_seconds.mean()) if run.env_seconds.size else 0.0,
    } | _cpu_timing(run)


def _cpu_timing(run: Rollout) -> dict[str, float]:
    """CPU-time twins of the wall-clock timings (``*_cpu_s``), where they were measured."""
    if run.act_cpu_seconds is None or run.env_cpu_seconds is None or not run.act_cpu_seconds.size:
        return {}
    return {
        "loop_cpu_s": float(run.act_cpu_seconds.sum() + run.env_cpu_seconds.sum()),
        "controller_step_cpu_s": float(run.act_cpu_seconds.mean()),
        "env_step_cpu_s": float(run.env_cpu_seconds.mean()),
    }


def _episode(
    env: Any,
    policy: Any,
    spec_fields: dict[str, Any],
    seed: int,
    steps: int,
    who: str,
    recorded: RecordedStart | None = None,
    seed_key: bytes = PUBLIC_KEY,
) -> dict[str, Any]:
    start = time.perf_counter()
    options = None if recorded is None else recorded.reset_options(steps)
    run = rollout(env, policy, seed, steps, who, options, seed_key)
    base, cfg = env.unwrapped, env.unwrapped.config
    record = dict(spec_fields)
    record["arena_size"] = float(cfg.arena_size)
    record.update(
        score(run, base.scenario_name, cfg.arena_size, cfg.sense_radius, cfg.k_max, cfg.body_radius, config=cfg)
    )
    if recorded is not None:
        record["start"] = recorded.describe()
    record["timing"] = _timing(run, time.perf_counter() - start)
    record.update(provenance())
    return record


def run_episode(spec: EpisodeSpec, timeout: float | None = None, limits: PolicyLimits | None = None) -> dict[str, Any]:
    """One episode as a pure function of its spec (the unit of work of every sweep).

    A built-in policy is built here from the env's observation-only view; a third-party one
    runs in its own process (:mod:`leaderboard.sandbox.host`), which is started before the env exists
    here and only ever sees observations.

    Args:
        spec: The episode.
        timeout: Seconds the third-party policy's part of the episode (import included) may take.
        limits: The limits of a third-party policy's process (default: :class:`PolicyLimits`).

    Raises:
        PolicyError: if the policy cannot be built, misbehaves, or runs out of time.
    """
    deadline = Deadline.after(timeout)
    host = host_for(spec.policy, deadline, limits) if is_third_party(spec.policy) else None
    env = spec.make_env()
    try:
        if host is not None:
            policy: Any = RemotePolicy(host, EnvDescription.of(env), deadline)
        else:
            # First: it refuses a checkpoint that is no regular file before anything loads it.
            fingerprint = policy_fingerprint(spec.policy, spec.scenario, dict(spec.policy_options))
            policy = build_policy(spec.policy, env, dict(spec.policy_options))
        fields = spec.key_fields()
        record = _episode(env, policy, fields, spec.seed, spec.steps, spec.policy, spec.start, spec.seed_key)
        # Read after the episode: it covers the local modules the policy imported while playing it.
        record["fingerprint"] = host.fingerprint if host is not None else fingerprint
        return record
    finally:
        env.close()


def evaluate(
    policy: str | Callable[[Any], Any] | Any,
    env: str | Any,
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    *,
    n_agents: int = 10,
    steps: int = 120,
    noise_sigma: float = 0.0,
    dropout_rate: float = 0.0,
    name: str | None = None,
    sandbox: bool = False,
    **policy_options: Any,
) -> list[dict[str, Any]]:
    """Score a policy on the given seeds; one record per episode (see the module docstring).

    Args:
        policy: A built-in name or ``"module:factory"`` (run in a process of its own); a factory
            ``factory(view) -> policy`` (it gets the env's observation-only view); or a policy
            object (reused across seeds: its ``reset(seed)`` must forget the episode).
        env: A scenario name / id (built with ``n_agents``, ``steps``, ``noise_sigma`` and
            ``dropout_rate``), or a spin_envs env to use as it is.
        seeds: Episode seeds.
        n_agents: Swarm size when ``env`` is a name.
        steps: Horizon when ``env`` is a name; for an env object its own ``max_cycles``.
        noise_sigma: Observation noise when ``env`` is a name.
        dropout_rate: Coordinate dropout when ``env`` is a name.
        name: The ``policy`` field of the records (default: derived from ``policy``).
        sandbox: Run a factory in a sandboxed process of its own, as a ``"module:factory"``
            is (:mod:`leaderboard.sandbox.host`). Otherwise a factory or a policy object runs
            in this process, with access to everything in it: trusted code only.
        **policy_options: Config overrides for a built-in policy (``coupling="interference"``).

    Raises:
        ValueError: if ``sandbox`` is asked for a policy object (it lives in this process already).
    """
    if isinstance(env, str):
        env = EpisodeSpec(env, "-", n_agents, 0, steps, noise_sigma, dropout_rate).make_env()
    base = env.unwrapped
    horizon = int(base.max_cycles)
    own: PolicyHost | None = None
    if isinstance(policy, str) and is_third_party(policy):
        who = name or policy
        policy = RemotePolicy(host_for(policy, Deadline.after(None)), EnvDescription.of(env), Deadline.after(None))
    elif sandbox and not isinstance(policy, str):
        if hasattr(policy, "act"):
            raise ValueError(f"sandbox=True is invalid for the policy object {policy!r}: expected a factory")
        who = name or str(getattr(policy, "__qualname__", "factory"))
        own = PolicyHost(who, factory=policy)
        forever = Deadline.after(None)
        own.handshake(forever)
        policy = RemotePolicy(own, EnvDescription.of(env), forever)
    elif isinstance(policy, str) or callable(policy) and not hasattr(policy, "act"):
        who = name or (policy if isinstance(policy, str) else str(getattr(policy, "__qualname__", "factory")))
        policy = build_policy(policy, env, policy_options)
    else:
        who = name or type(policy).__name__
    coupling = policy_options.get("coupling", getattr(getattr(policy, "config", None), "coupling", None))
    sigma, rate = _stress_of(env)
    fields = {
        "scenario": base.scenario_name,
        "policy": who,
        "n_agents": base.config.n_agents,
        "steps": horizon,
        "noise_sigma": sigma,
        "dropout_rate": rate,
        "coupling": coupling if isinstance(coupling, str) else None,
        "variant": None,
        "starts": None,
    }
    try:
        return [_episode(env, policy, {**fields, "seed": int(s)}, int(s), horizon, who) for s in seeds]
    finally:
        if own is not None:
            own.close()


def _stress_of(env: Any) -> tuple[float, float]:
    """``(noise_sigma, dropout_rate)`` of the stress wrappers around ``env``."""
    from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise

    sigma = rate = 0.0
    layer = env
    while layer is not None and layer is not getattr(layer, "unwrapped", None):
        if isinstance(layer, GaussianObservationNoise):
            sigma = float(layer.sigma)
        elif isinstance(layer, CoordinateDropout):
            rate = float(layer.rate)
        layer = getattr(layer, "env", None)
    return sigma, rate


@functools.lru_cache(maxsize=1)
def provenance() -> dict[str, str | None]:
    """``version`` of spin-bench and the ``git_revision`` of its checkout (``None`` outside git).

    The revision is the short commit hash, with ``+dirty`` when tracked files differ from it.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("spin-bench")
    except PackageNotFoundError:
        ver = spin_envs.__version__
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True).stdout

    try:
        rev: str | None = git("rev-parse", "--short=12", "HEAD").strip() or None
        if rev and git("status", "--porcelain", "--untracked-files=no").strip():
            rev += "+dirty"
    except (OSError, subprocess.SubprocessError):
        rev = None
    return {"version": ver, "git_revision": rev}
