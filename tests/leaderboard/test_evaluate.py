"""The evaluator: ground-truth metrics, the same starts for every policy, entropy and clique rules."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import spin_envs
from leaderboard.evaluation import metrics as M
from leaderboard.evaluation.evaluate import (
    EpisodeSpec,
    PolicyError,
    evaluate,
    rollout,
    run_episode,
    score,
)
from leaderboard.sandbox.seeds import policy_seed
from spin_policies.topology import build_topology

STEPS = 25


class ConstantPolicy:
    """Always the same action; optionally a fixed behaviour distribution."""

    def __init__(self, env: Any, action: list[float], distribution: list[float] | None = None) -> None:
        self.agents = list(env.possible_agents)
        self.action = np.asarray(action, np.float32)
        self.distribution = distribution
        self.seeds: list[int | None] = []

    def reset(self, seed: int | None = None) -> None:
        self.seeds.append(seed)

    def act(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        return {a: self.action.copy() for a in self.agents}

    def behaviour_distribution(self) -> np.ndarray | None:
        if self.distribution is None:
            return None
        return np.tile(np.asarray(self.distribution, float), (len(self.agents), 1))


def test_record_has_every_metric_and_trace() -> None:
    (record,) = evaluate("apf", "multi_goal", [3], steps=STEPS)
    for name in (
        "initial",
        "final",
        "improvement",
        "p90",
        "mad",
        "path_length",
        "policy_entropy",
        "policy_entropy_final",
        "spatial_entropy",
        "voronoi_variance",
        "lloyd_cost",
        "lloyd_cost_initial",
        "coverage_ratio",
        "min_distance",
        "overlaps",
        "steps_to_90",
        "clique_count_final",
        "clique_size_final",
        "goal_balance",
    ):
        assert name in record, name
    assert (record["scenario"], record["policy"], record["seed"], record["steps"]) == ("multi_goal", "apf", 3, STEPS)
    traces = record["traces"]
    assert len(traces["task"]) == len(traces["clique_count"]) == len(traces["clique_size"]) == STEPS + 1
    assert len(traces["policy_entropy"]) == STEPS
    assert sum(record["goal_balance"]) == 10
    # APF gathers the swarm on three goals, which covers the arena worse than a uniform start.
    assert record["lloyd_cost_initial"] < record["lloyd_cost"]
    assert set(record["timing"]) == {
        "wall_s", "loop_s", "controller_step_s", "env_step_s", "loop_cpu_s", "controller_step_cpu_s", "env_step_cpu_s"
    }  # fmt: skip
    assert record["version"]


@pytest.mark.parametrize("scenario", ["tracking", "coverage", "multi_goal"])
def test_metrics_come_from_the_true_state_even_under_noise(scenario: str) -> None:
    env = spin_envs.make(scenario, noise_sigma=4.0, dropout_rate=0.3, max_cycles=STEPS)
    (record,) = evaluate("cbba", env, [1])
    assert (record["noise_sigma"], record["dropout_rate"]) == (4.0, 0.3)
    base = env.unwrapped
    # The env was left at the episode's end: its true metric is the record's final value.
    assert record["final"] == pytest.approx(base.task_metric(), abs=1e-12)
    pos, tgt = base.positions, base.targets
    assert np.allclose(record["traces"]["final_positions"], pos)
    assert record["final"] == pytest.approx(M.task_metric(scenario, pos, tgt))
    assert record["voronoi_variance"] == pytest.approx(M.voronoi_area_variance(pos))
    assert record["spatial_entropy"] == pytest.approx(M.spatial_entropy(pos))
    p90, mad = M.p90_and_mad(M.task_distances(scenario, pos, tgt))
    assert (record["p90"], record["mad"]) == (pytest.approx(p90), pytest.approx(mad))
    sign = 1 if scenario == "coverage" else -1
    assert record["improvement"] == pytest.approx(sign * (record["final"] - record["initial"]))


def test_every_policy_gets_the_same_starts() -> None:
    initial = {p: [r["initial"] for r in evaluate(p, "tracking", [0, 1], steps=5)] for p in ("apf", "cbba", "random")}
    assert initial["apf"] == initial["cbba"] == initial["random"]
    assert initial["apf"][0] != initial["apf"][1]


def test_policy_entropy_uses_the_behaviour_distribution_when_there_is_one() -> None:
    env = spin_envs.make("tracking", max_cycles=STEPS)
    uniform = ConstantPolicy(env, [1, 0, 0, 0, 0], distribution=[0.2] * 5)
    (record,) = evaluate(uniform, env, [0])
    assert record["policy_entropy"] == pytest.approx(math.log(5))
    assert uniform.seeds == [policy_seed(0, "ConstantPolicy")]  # derived, never the env's seed


def test_policy_entropy_falls_back_to_the_normalised_action() -> None:
    env = spin_envs.make("tracking", max_cycles=STEPS)
    (hold,) = evaluate(ConstantPolicy(env, [1, 0, 0, 0, 0]), env, [0])
    assert hold["policy_entropy"] == 0.0
    (half,) = evaluate(ConstantPolicy(env, [0, 0.5, 0.5, 0, 0]), env, [0])
    assert half["policy_entropy"] == pytest.approx(math.log(2))
    assert half["policy_entropy_final"] == pytest.approx(math.log(2))


def test_cliques_are_computed_from_true_positions_for_every_policy() -> None:
    env = spin_envs.make("coverage", max_cycles=STEPS)
    policy = ConstantPolicy(env, [1, 0, 0, 0, 0])  # holds still: the start is the whole trajectory
    run = rollout(env, policy, seed=5)
    record = score(run, "coverage")
    start = build_topology(run.positions[0], 15.0, 8)
    assert record["traces"]["clique_count"][0] == start.count
    assert record["traces"]["clique_size"][0] == pytest.approx(start.mean_size)
    assert record["path_length"] == 0.0
    # An agent alone is a clique of one: a far-apart pair gives two cliques of size 1.
    far = np.array([[[10.0, 10.0], [90.0, 90.0]]] * 2)
    alone = score(type(run)(far, np.zeros((2, 9, 2)) + 50, np.zeros(1), np.zeros(1), np.zeros(1)), "coverage")
    assert alone["clique_count_final"] == 2 and alone["clique_size_final"] == 1.0


def test_actions_outside_the_space_are_an_error_naming_the_policy() -> None:
    env = spin_envs.make("tracking", max_cycles=STEPS)
    with pytest.raises(PolicyError, match=r"policy 'bad'.*outside the action space"):
        evaluate(ConstantPolicy(env, [2.0, 0, 0, 0, 0]), env, [0], name="bad")
    with pytest.raises(PolicyError, match="shape"):
        evaluate(ConstantPolicy(env, [0.0, 0, 0, 0]), env, [0], name="short")


def test_run_episode_is_a_pure_function_of_its_spec() -> None:
    spec = EpisodeSpec(
        "tracking",
        "spin",
        n_agents=6,
        seed=2,
        steps=15,
        noise_sigma=1.0,
        coupling="interference",
        policy_options=(("coupling", "interference"),),
    )
    a, b = run_episode(spec), run_episode(spec)
    a.pop("timing"), b.pop("timing")
    assert a == b
    assert a["coupling"] == "interference" and a["n_agents"] == 6


def test_evaluate_accepts_a_factory_and_rejects_unknown_names() -> None:
    records = evaluate(lambda env: ConstantPolicy(env, [1, 0, 0, 0, 0]), "coverage", [0, 1], steps=5, name="hold")
    assert [r["seed"] for r in records] == [0, 1] and records[0]["policy"] == "hold"
    with pytest.raises(ValueError, match="expected one of .*apf"):
        evaluate("no_such_policy", "coverage", [0], steps=5)


def test_env_overrides_are_part_of_the_episode_identity() -> None:
    spec = EpisodeSpec("coverage", "apf", n_agents=20, steps=5, env_options=(("arena_size", 140.0),))
    record = run_episode(spec)
    assert spec.variant == record["variant"] == "arena_size=140.0"
    assert record["arena_size"] == 140.0
    assert EpisodeSpec("coverage", "apf").variant is None
