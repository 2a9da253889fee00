"""The law of each fault, against the plain world run in lockstep from the same seed: who is
struck and when, what a failed, stuck or lying agent does to the state and to its peers'
observations, how old a delayed observation is, and how often a link is lost (rates checked
against their binomial spread)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import spin_envs
from spin_envs import kernels
from spin_envs.faults import BYZANTINE_SHIFT

#: Tolerance of a rate estimated from ``n`` Bernoulli draws: this many binomial standard
#: deviations (a false alarm about once in 15,000 runs of a test).
SIGMAS = 4.0


def binomial_tolerance(p: float, n: int) -> float:
    return SIGMAS * math.sqrt(p * (1 - p) / n)


def lockstep(
    env_id: str, faults: dict[str, Any], steps: int, e: int = 40, seed: int = 11, **cfg: Any
) -> tuple[Any, Any, list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Plain and faulty vector envs from one seed under the same random actions.

    Returns:
        ``(plain env, faulty env, plain obs per step, faulty obs per step, actions per step)``;
        the observation lists hold ``steps + 1`` arrays ``(E, N, D)``.
    """
    plain = spin_envs.make_vec(env_id, num_envs=e, **cfg)
    faulty = spin_envs.make_vec(env_id, num_envs=e, **cfg, **faults)
    clean, seen = [plain.reset(seed=seed)[0]], [faulty.reset(seed=seed)[0]]
    rng = np.random.default_rng(seed)
    actions = []
    for _ in range(steps):
        act = rng.random((e, plain.config.n_agents, 5))
        actions.append(act)
        clean.append(plain.step(act)[0])
        seen.append(faulty.step(act)[0])
    return plain, faulty, clean, seen, actions


# ------------------------------------------------------------------ attrition
@pytest.mark.parametrize("p", [0.2, 0.7])
def test_a_fraction_p_has_failed_by_the_end_at_steps_spread_over_the_episode(p: float) -> None:
    horizon, e = 40, 400
    vec = spin_envs.make_vec("tracking", num_envs=e, attrition_rate=p, max_cycles=horizon)
    vec.reset(seed=3)
    failed_at = vec.world.fault_state.failed_at.copy()
    struck = failed_at != kernels.NEVER
    assert abs(struck.mean() - p) <= binomial_tolerance(p, struck.size)
    onsets = failed_at[struck]
    assert onsets.min() >= 1 and onsets.max() <= horizon
    # Uniform on {1, …, T}: each quarter of the episode holds a quarter of the failures.
    quarters = np.histogram(onsets, bins=[1, 11, 21, 31, 41])[0] / len(onsets)
    assert np.abs(quarters - 0.25).max() <= binomial_tolerance(0.25, len(onsets))
    hold = np.zeros((e, 10, 5))
    ended = np.zeros(e, bool)  # copies whose agents have all failed restart with new draws
    for t in range(1, horizon + 1):
        ended |= vec.step(hold)[2]
        np.testing.assert_array_equal(vec.alive[~ended], (failed_at > t)[~ended])
    np.testing.assert_array_equal(ended, struck.all(axis=1))
    np.testing.assert_array_equal(vec.failed_fraction()[~ended], struck.mean(axis=1)[~ended])


def test_a_failed_agent_stops_terminates_leaves_the_agents_and_is_still_seen() -> None:
    # Two agents in sensing range, two far away: none collide within the episode.
    seen_dead = 0
    start = np.array([[50.0, 50.0], [60.0, 50.0], [10.0, 10.0], [90.0, 90.0]])
    env = spin_envs.make("coverage", n_agents=4, attrition_rate=1.0, max_cycles=12)
    obs, _ = env.reset(seed=5, options={"positions": start})
    base = env.unwrapped
    failed_at = base.world.fault_state.failed_at[0]
    failed_at[:] = [3, 9, 6, 12]  # a chosen order, so that agent_1 outlives agent_0 in its range
    peer = base.layout["peers"]
    rng = np.random.default_rng(0)
    frozen: dict[str, np.ndarray] = {}
    for t in range(1, 13):
        live = list(env.agents)
        if not live:  # every agent has failed: the episode is over
            break
        # agent_1 holds still, to keep agent_0 in its range
        obs, _, terms, truncs, _ = env.step({a: rng.random(5) * (a != "agent_1") for a in live})
        assert set(obs) == set(live)
        for a in live:
            i = base.possible_agents.index(a)
            assert terms[a] == (failed_at[i] <= t)
            if terms[a]:
                assert a not in env.agents
                assert not obs[a].any()  # a failed agent observes nothing
                frozen[a] = base.world.positions[0, i].copy()
        for a, where in frozen.items():  # it neither moves nor coasts
            np.testing.assert_array_equal(base.world.positions[0, base.possible_agents.index(a)], where)
            np.testing.assert_array_equal(base.world.velocities[0, base.possible_agents.index(a)], 0.0)
        if "agent_0" in frozen and "agent_1" in env.agents and obs["agent_1"][base.layout["peer_mask"]][0]:
            row = obs["agent_1"]
            pos = base.world.positions[0]
            np.testing.assert_allclose(row[peer][:2], pos[0] - pos[1], rtol=0, atol=1e-5)
            seen_dead += 1
    assert not env.agents
    assert seen_dead


def test_live_agents_still_collide_with_a_failed_one() -> None:
    vec = spin_envs.make_vec("coverage", num_envs=1, n_agents=2, attrition_rate=1.0, max_cycles=40)
    vec.reset(seed=0, options={"positions": np.array([[[50.0, 50.0], [30.0, 50.0]]])})
    fs = vec.world.fault_state
    fs.failed_at[0] = [1, kernels.NEVER]  # agent 0 fails at once; agent 1 runs into it
    right = np.zeros((1, 2, 5))
    right[0, 1, 2] = 1.0
    gaps = []
    for _ in range(30):
        vec.step(right)
        gaps.append(np.linalg.norm(vec.world.positions[0, 1] - vec.world.positions[0, 0]))
    assert min(gaps) >= vec.config.min_distance - 1e-6


def test_the_task_metric_and_reward_are_over_the_survivors() -> None:
    vec = spin_envs.make_vec("coverage", num_envs=30, attrition_rate=0.6, max_cycles=30)
    vec.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        _, reward, *_ = vec.step(rng.random((30, 10, 5)))
    world, cfg = vec.world, vec.config
    alive = vec.alive
    assert 0 < alive.sum() < alive.size
    for e in range(30):
        if not alive[e].any():
            assert np.isnan(vec.task_metric()[e])
            continue
        kept = world.positions[e][alive[e]][None]
        want = world.scenario.task_metric(kept, world.targets[e][None], cfg)[0]
        assert vec.task_metric()[e] == pytest.approx(want, rel=1e-12)
        assert reward[e] == pytest.approx(world.scenario.reward(kept, world.targets[e][None], cfg)[0], rel=1e-12)


def test_a_copy_whose_agents_have_all_failed_terminates_and_resets() -> None:
    vec = spin_envs.make_vec("tracking", num_envs=4, n_agents=3, attrition_rate=1.0, max_cycles=50)
    vec.reset(seed=1)
    last = vec.world.fault_state.failed_at.max(axis=1)
    hold = np.zeros((4, 3, 5))
    first = int(last.min())
    for t in range(1, first + 1):
        _, _, terminated, truncated, infos = vec.step(hold)
        np.testing.assert_array_equal(terminated, last == t)
        assert not truncated.any()
        np.testing.assert_array_equal(infos["alive"], vec.alive)
    # The next step restarts the ended copies with every agent live and new failure steps.
    _, reward, terminated, _, infos = vec.step(hold)
    done = last == first
    assert not terminated[done].any() and (reward[done] == 0).all()
    assert infos["alive"][done].all()
    np.testing.assert_array_equal(vec.world.t[done], 0)


# ------------------------------------------------------------------ stuck actuators
def test_a_stuck_agent_moves_as_if_its_actions_were_zero_from_its_onset() -> None:
    e, steps = 20, 30
    plain = spin_envs.make_vec("multi_goal", num_envs=e, max_cycles=steps)
    stuck = spin_envs.make_vec("multi_goal", num_envs=e, max_cycles=steps, stuck_rate=0.5)
    plain.reset(seed=4)
    stuck.reset(seed=4)
    stuck_at = stuck.world.fault_state.stuck_at
    assert 0 < (stuck_at != kernels.NEVER).mean() < 1
    rng = np.random.default_rng(4)
    for t in range(1, steps):
        act = rng.random((e, 10, 5))
        held = act.copy()
        held[stuck_at <= t] = 0.0  # the action of the step to t is ignored once t reaches the onset
        obs_plain = plain.step(held)[0]
        obs_stuck = stuck.step(act)[0]
        np.testing.assert_array_equal(stuck.world.positions, plain.world.positions)
        np.testing.assert_array_equal(obs_stuck, obs_plain)  # the policy is not told


def test_stall_onsets_follow_the_attrition_law() -> None:
    vec = spin_envs.make_vec("tracking", num_envs=400, stuck_rate=0.3, max_cycles=20)
    vec.reset(seed=9)
    stuck_at = vec.world.fault_state.stuck_at
    struck = stuck_at != kernels.NEVER
    assert abs(struck.mean() - 0.3) <= binomial_tolerance(0.3, struck.size)
    assert stuck_at[struck].min() >= 1 and stuck_at[struck].max() <= 20
    assert vec.alive.all()


# ------------------------------------------------------------------ byzantine
def test_liars_are_a_fraction_p_displaced_by_the_documented_size_in_a_uniform_direction() -> None:
    vec = spin_envs.make_vec("coverage", num_envs=400, byzantine_rate=0.4)
    vec.reset(seed=6)
    shift = vec.world.fault_state.shift
    size = np.linalg.norm(shift, axis=-1)
    liars = size > 0
    assert abs(liars.mean() - 0.4) <= binomial_tolerance(0.4, liars.size)
    np.testing.assert_allclose(size[liars], BYZANTINE_SHIFT * vec.config.sense_radius, rtol=1e-12)
    unit = shift[liars] / size[liars][:, None]
    # A uniform direction: the mean unit vector's components have spread sqrt(1/2)/sqrt(n).
    assert np.abs(unit.mean(axis=0)).max() <= SIGMAS * math.sqrt(0.5 / len(unit))


def test_peers_see_a_liar_at_its_displaced_position_and_nothing_else_changes() -> None:
    cfg = {"n_agents": 20, "arena_size": 60.0, "max_cycles": 8}
    plain, faulty, clean, seen, _ = lockstep("coverage", {"byzantine_rate": 0.5}, steps=8, e=10, **cfg)
    np.testing.assert_array_equal(faulty.world.positions, plain.world.positions)  # motion is normal
    lay = plain.world.layout
    shift = faulty.world.fault_state.shift
    k = plain.config.k_max
    own = np.r_[0 : lay["peers"].start]
    checked = 0
    for c, s in zip(clean, seen, strict=True):
        np.testing.assert_array_equal(s[..., own], c[..., own])  # a liar's own observation is normal
        np.testing.assert_array_equal(s[..., lay["peer_mask"]], c[..., lay["peer_mask"]])
    # The last frame: which peer sits in each slot, from the true positions.
    pos = plain.world.positions
    c, s = clean[-1], seen[-1]
    for e in range(10):
        for i in range(20):
            for slot in range(k):
                if c[e, i, lay["peer_mask"].start + slot] == 0:
                    continue
                rel = c[e, i, lay["peers"].start + 2 * slot : lay["peers"].start + 2 * slot + 2]
                j = int(np.argmin(np.linalg.norm(pos[e] - (pos[e, i] + rel), axis=1)))
                got = s[e, i, lay["peers"].start + 2 * slot : lay["peers"].start + 2 * slot + 2]
                np.testing.assert_allclose(got, rel + shift[e, j], rtol=0, atol=1e-4)
                checked += 1
    assert checked > 100


# ------------------------------------------------------------------ observation delay
@pytest.mark.parametrize("d", [1, 3])
def test_a_delayed_observation_is_d_steps_old_and_the_first_d_repeat_the_reset_one(d: int) -> None:
    _, _, clean, seen, _ = lockstep("tracking", {"obs_delay": d}, steps=10, e=5, max_cycles=10)
    for t, s in enumerate(seen):
        np.testing.assert_array_equal(s, clean[max(t - d, 0)])


def test_a_delay_starts_afresh_after_an_autoreset() -> None:
    plain = spin_envs.make_vec("coverage", num_envs=3, max_cycles=4)
    late = spin_envs.make_vec("coverage", num_envs=3, max_cycles=4, obs_delay=2)
    clean, seen = [plain.reset(seed=0)[0]], [late.reset(seed=0)[0]]
    hold = np.zeros((3, 10, 5))
    for _ in range(9):  # the 5th step resets every copy (next_step autoreset)
        clean.append(plain.step(hold)[0])
        seen.append(late.step(hold)[0])
    expect = [0, 0, 0, 1, 2, 5, 5, 5, 6, 7]  # frames 0-4 are episode one, 5-9 episode two
    for t, s in enumerate(seen):
        np.testing.assert_array_equal(s, clean[expect[t]])


# ------------------------------------------------------------------ link loss
@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_each_occupied_peer_slot_is_lost_with_probability_p_and_zeroed_and_masked(p: float) -> None:
    cfg = {"n_agents": 20, "arena_size": 60.0, "max_cycles": 6}
    _, _, clean, seen, _ = lockstep("multi_goal", {"link_loss": p}, steps=6, e=30, **cfg)
    lay = spin_envs.make_vec("multi_goal", **cfg).world.layout
    k = 8
    occupied = lost = 0
    for c, s in zip(clean, seen, strict=True):
        np.testing.assert_array_equal(s[..., : lay["peers"].start], c[..., : lay["peers"].start])
        mask_c, mask_s = c[..., lay["peer_mask"]], s[..., lay["peer_mask"]]
        assert not (mask_s > mask_c).any()  # an empty slot never fills
        gone = (mask_c == 1) & (mask_s == 0)
        kept = mask_s == 1
        pc = c[..., lay["peers"]].reshape(*c.shape[:2], k, 2)
        ps = s[..., lay["peers"]].reshape(*s.shape[:2], k, 2)
        assert not ps[gone].any()
        np.testing.assert_array_equal(ps[kept], pc[kept])
        occupied += int((mask_c == 1).sum())
        lost += int(gone.sum())
    assert occupied > 2000
    assert abs(lost / occupied - p) <= binomial_tolerance(p, occupied)


def test_links_are_lost_independently_from_step_to_step() -> None:
    p = 0.5
    cfg = {"n_agents": 20, "arena_size": 60.0, "max_cycles": 2}
    plain = spin_envs.make_vec("coverage", num_envs=200, **cfg)
    lossy = spin_envs.make_vec("coverage", num_envs=200, **cfg, link_loss=p)
    lay = plain.world.layout
    masks = []
    for env in (plain, lossy):
        env.reset(seed=8)
        first = env.world.obs[..., lay["peer_mask"]].copy()
        second = env.step(np.zeros((200, 20, 5)))[0][..., lay["peer_mask"]]  # nobody moves
        masks.append((first, second))
    (c0, c1), (s0, s1) = masks
    np.testing.assert_array_equal(c0, c1)
    both = c0 == 1
    n = int(both.sum())
    lost_twice = ((s0 == 0) & (s1 == 0) & both).sum() / n
    assert abs(lost_twice - p * p) <= binomial_tolerance(p * p, n)


@pytest.mark.parametrize("env_id", ["spin/Tracking-v0", "spin/Coverage-v0", "spin/MultiGoal-v0"])
def test_each_scenarios_masked_survivor_scores_match_scoring_the_survivors_alone(env_id: str) -> None:
    from spin_envs.scenarios.base import over_survivors

    vec = spin_envs.make_vec(env_id, num_envs=60, max_cycles=20)
    vec.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(12):
        vec.step(rng.random((60, 10, 5)))
    world, cfg, sc = vec.world, vec.config, vec.world.scenario
    alive = rng.random((60, 10)) < rng.random((60, 1))  # survivors' fractions from 0 to 1
    alive[0], alive[1], alive[2] = False, True, np.arange(10) == 3  # none, all, one
    assert len(set(alive.sum(axis=1).tolist())) >= 8
    # The generic path: each group of copies with the same survivors' count scored on its own.
    for masked, score, empty in ((sc.survivor_metric, sc.task_metric, np.nan), (sc.survivor_reward, sc.reward, 0.0)):
        want = over_survivors(score, world.positions, world.targets, alive, cfg, empty)
        np.testing.assert_allclose(masked(world.positions, world.targets, alive, cfg), want, rtol=1e-12, atol=0)
    full = np.ones_like(alive)
    np.testing.assert_array_equal(
        sc.survivor_reward(world.positions, world.targets, full, cfg), sc.reward(world.positions, world.targets, cfg)
    )


def test_the_survivor_mean_kernel_matches_a_python_loop() -> None:
    from spin_envs.scenarios.base import survivor_mean

    rng = np.random.default_rng(2)
    values, alive = rng.random((50, 7)), rng.random((50, 7)) < 0.5
    alive[0] = False
    want = [np.mean(v[a]) if a.any() else -1.0 for v, a in zip(values, alive, strict=True)]
    np.testing.assert_allclose(survivor_mean(values, alive, empty=-1.0), want, rtol=1e-13)
    assert np.isnan(survivor_mean(values, alive)[0])
