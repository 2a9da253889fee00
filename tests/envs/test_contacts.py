"""Body contacts and the safety penalties of the shaped reward, against plain Python loops.

The compiled scan (:func:`spin_envs.contacts.body_contacts`, dense and grid) is checked on random
states and on the lines themselves: a pair exactly at the overlap threshold and one float step
either side, agents exactly on a wall and exactly at the wall reach. The penalised reward of
every scenario is checked against the reference, and weights of 0 leave today's reward bit for bit.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import spin_envs
from spin_envs import kernels
from spin_envs.contacts import CONTACT_TOLERANCE, body_contacts, overlap_threshold, wall_reach

RADIUS, SIDE = 2.0, 100.0


def naive_contacts(pos: np.ndarray, radius: float, side: float) -> tuple[np.ndarray, np.ndarray]:
    """``(E, N)`` overlapping peers and wall flags, by loops over every copy, agent and peer."""
    threshold, reach = 2.0 * radius - CONTACT_TOLERANCE, radius - CONTACT_TOLERANCE
    e, n = pos.shape[:2]
    overlaps, walls = np.zeros((e, n), np.int64), np.zeros((e, n), bool)
    for c in range(e):
        for i in range(n):
            x, y = float(pos[c, i, 0]), float(pos[c, i, 1])
            walls[c, i] = min(x, side - x, y, side - y) < reach
            for j in range(n):
                dx, dy = x - float(pos[c, j, 0]), y - float(pos[c, j, 1])
                overlaps[c, i] += j != i and math.sqrt(dx * dx + dy * dy) < threshold
    return overlaps, walls


def edge_copy(n: int) -> np.ndarray:
    """``(N, 2)``: three pairs at, below and above the overlap threshold, wall cases, the rest far apart.

    Agents 0–5 are the pairs (``x`` distance exactly the threshold, one float step below, one
    above: ``2t − t`` and ``2t − nextafter(t)`` are exact); 6–11 sit exactly on the left and the
    right wall, exactly at the reach, a step inside it and a step beyond it, and exactly at the
    reach of the top wall.
    """
    t, reach = overlap_threshold(RADIUS), wall_reach(RADIUS)
    pos = np.empty((n, 2))
    for k, first in enumerate([t, np.nextafter(t, 9.0), np.nextafter(t, 0.0)]):
        pos[2 * k] = [first, 10.0 + 10.0 * k]
        pos[2 * k + 1] = [2.0 * t, 10.0 + 10.0 * k]
    walls_x = [0.0, SIDE, reach, np.nextafter(reach, 0.0), np.nextafter(reach, 9.0)]
    for k, x in enumerate(walls_x):
        pos[6 + k] = [x, 45.0 + 10.0 * k]
    pos[11] = [50.0, SIDE - reach]
    rest = np.stack(np.meshgrid(np.arange(20.0, 91.0, 5.0), np.arange(20.0, 91.0, 5.0)), -1).reshape(-1, 2)
    pos[12:] = rest[: n - 12]
    return pos


#: Overlap counts and wall flags of the first 12 agents of :func:`edge_copy`.
EDGE_OVERLAPS = [0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0]
EDGE_WALLS = [False] * 6 + [True, True, False, True, False, False]


@pytest.mark.parametrize("n", [12, 40, kernels.DENSE_MAX + 1, 150])  # the pair scan and the grid
@pytest.mark.parametrize("seed", range(3))
def test_contacts_match_the_naive_loops_on_random_states_and_on_the_lines(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, SIDE, size=(4, n, 2))
    pos[1] = rng.uniform(0.0, 12.0 * math.sqrt(n), size=(n, 2)).clip(0.0, SIDE)  # a crowd: many overlaps
    pos[2, : n // 2] = pos[2, n // 2 : 2 * (n // 2)] + rng.uniform(-3.0, 3.0, size=(n // 2, 2))
    pos[3] = edge_copy(n)
    # The edge pairs' distances are what their construction says (the premise of the checks below).
    t = overlap_threshold(RADIUS)
    assert [math.dist(pos[3, 2 * k], pos[3, 2 * k + 1]) for k in range(3)] == [
        t,
        np.nextafter(t, 0.0),
        np.nextafter(t, 9.0),
    ]
    overlaps, walls = body_contacts(pos, RADIUS, SIDE)
    ref_overlaps, ref_walls = naive_contacts(pos, RADIUS, SIDE)
    np.testing.assert_array_equal(overlaps, ref_overlaps)
    np.testing.assert_array_equal(walls, ref_walls)
    assert overlaps[1].sum() > 0 and overlaps[2].sum() > 0 and walls.sum() > 0
    assert overlaps[3, :12].tolist() == EDGE_OVERLAPS and overlaps[3, 12:].sum() == 0
    assert walls[3, :12].tolist() == EDGE_WALLS and not walls[3, 12:].any()
    # Without an arena: the same overlaps, no wall test.
    no_arena, no_walls = body_contacts(pos, RADIUS)
    np.testing.assert_array_equal(no_arena, ref_overlaps)
    assert not no_walls.any()


def test_point_agents_never_touch() -> None:
    pos = np.zeros((1, 3, 2))
    overlaps, walls = body_contacts(pos, 0.0, SIDE)
    assert not overlaps.any() and not walls.any()


def _step_pair(env_id: str, **penalties: float) -> tuple[spin_envs.vector.SwarmVectorEnv, list[np.ndarray]]:
    """Seeded crowded steps of a batched env (no exclusion, so bodies overlap); the rewards of each step."""
    env = spin_envs.make_vec(env_id, num_envs=3, n_agents=12, arena_size=40.0, exclusion_sweeps=0, **penalties)
    env.reset(seed=[11, 12, 13])
    rng = np.random.default_rng(3)
    rewards = []
    for _ in range(12):
        _, reward, *_ = env.step(rng.random((3, 12, 5)).astype(np.float32))
        rewards.append(reward.copy())
    return env, rewards


@pytest.mark.parametrize("env_id", ["tracking", "coverage", "multi_goal"])
def test_the_penalised_reward_is_the_task_reward_less_the_mean_penalty(env_id: str) -> None:
    plain, plain_rewards = _step_pair(env_id)
    zero, zero_rewards = _step_pair(env_id, overlap_penalty=0.0, wall_penalty=0.0)
    assert plain.world.penalties is None and zero.world.penalties is None
    for a, b in zip(plain_rewards, zero_rewards, strict=True):
        assert a.tobytes() == b.tobytes()  # weights of 0: today's reward, bit for bit
    env, rewards = _step_pair(env_id, overlap_penalty=0.25, wall_penalty=0.5)
    np.testing.assert_array_equal(env.world.positions, plain.world.positions)  # rewards never move bodies
    overlaps, walls = naive_contacts(env.world.positions, env.config.body_radius, env.config.arena_size)
    expected = 0.25 * overlaps + 0.5 * walls
    assert overlaps.sum() > 0 and walls.sum() > 0
    np.testing.assert_array_equal(env.world.penalties, expected)
    np.testing.assert_array_equal(env.world.task_reward, plain_rewards[-1])
    np.testing.assert_allclose(rewards[-1], plain_rewards[-1] - expected.mean(axis=1), rtol=0, atol=1e-12)


def test_only_each_weight_counts_for_its_own_contacts() -> None:
    env, _ = _step_pair("tracking", overlap_penalty=1.0)
    overlaps, walls = naive_contacts(env.world.positions, 2.0, 40.0)
    np.testing.assert_array_equal(env.world.penalties, overlaps)
    env, _ = _step_pair("tracking", wall_penalty=1.0)
    np.testing.assert_array_equal(env.world.penalties, walls)


def test_under_attrition_the_survivors_pay_and_a_failed_body_still_counts() -> None:
    kw = dict(num_envs=4, n_agents=12, arena_size=40.0, exclusion_sweeps=0, attrition_rate=0.9)
    env = spin_envs.make_vec("tracking", overlap_penalty=0.5, wall_penalty=0.5, **kw)
    plain = spin_envs.make_vec("tracking", **kw)
    for e in (env, plain):
        e.reset(seed=[1, 2, 3, 4])
    rng = np.random.default_rng(0)
    for _ in range(60):
        actions = rng.random((4, 12, 5)).astype(np.float32)
        _, reward, term, trunc, _ = env.step(actions)
        _, plain_reward, *_ = plain.step(actions)
        alive = env.world.alive
        if not (alive.all() or term.any() or trunc.any()):
            break
    assert not alive.all() and alive.any(axis=1).all()
    overlaps, walls = naive_contacts(env.world.positions, 2.0, 40.0)
    expected = np.where(alive, 0.5 * overlaps + 0.5 * walls, 0.0)
    np.testing.assert_array_equal(env.world.penalties, expected)
    mean = expected.sum(axis=1) / alive.sum(axis=1)
    np.testing.assert_allclose(reward, plain_reward - mean, rtol=0, atol=1e-12)


def test_a_clearance_charges_the_contacts_of_larger_bodies() -> None:
    clear, _ = _step_pair("tracking", overlap_penalty=1.0, wall_penalty=0.5, penalty_clearance=0.75)
    plain, _ = _step_pair("tracking", overlap_penalty=1.0, wall_penalty=0.5)
    np.testing.assert_array_equal(clear.world.positions, plain.world.positions)  # the bodies are the same
    overlaps, walls = naive_contacts(clear.world.positions, 2.75, 40.0)
    np.testing.assert_array_equal(clear.world.penalties, overlaps + 0.5 * walls)
    assert (clear.world.penalties > plain.world.penalties).any()
    assert (clear.world.penalties >= plain.world.penalties).all()


@pytest.mark.parametrize("name", ["overlap_penalty", "wall_penalty", "penalty_clearance"])
@pytest.mark.parametrize("bad", [-1.0, -1e-300, math.nan, math.inf, "0.1", True])
def test_a_negative_or_non_finite_weight_is_refused_with_its_name(name: str, bad: object) -> None:
    message = f"{name}={bad!r} is invalid: expected a finite number >= 0"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        spin_envs.make("tracking", **{name: bad})


def test_penalties_need_the_shaped_reward() -> None:
    message = (
        "wall_penalty=0.5 is invalid: expected 0 with reward_mode='zero' (the all-zero rewards have no penalty terms)"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        spin_envs.make("coverage", reward_mode="zero", wall_penalty=0.5)
    assert spin_envs.make("coverage", reward_mode="zero", wall_penalty=0.0).unwrapped.config.wall_penalty == 0.0
