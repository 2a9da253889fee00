"""The world step against a plain-loop reference, and its invariants from random states.

The references are written from the world step of docs/envs.md ("Body exclusion and its
tolerance": velocity update and cap, move, wall clamp) and, for step 4, from the
docstring of ``spin_envs.kernels.exclusion_vectorized`` (``exclusion="vectorized"``, Jacobi
sweeps), as one Python loop per agent and per pair. The prototype's pair-by-pair exclusion
(``exclusion="sequential"``) has its double-loop reference and tests in
``test_sequential_exclusion.py``; the invariants here cover both.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import spin_envs
from spin_envs import core
from spin_envs.config import WorldConfig

#: Largest penetration (4 − smallest centre distance) left by one step from a
#: start-like state (``sample_start`` positions, any speeds ≤ 2.6, any actions) at
#: densities up to 10× the paper's; measured worst 0.85 (docs/envs.md).
STEP_TOLERANCE = 1.0
#: The same from any non-overlapping state, a hexagonal pack converging at full speed
#: included; measured worst 1.37 (vectorized) and 2.55 (sequential: one pair at a time
#: leaves more of a pile-up after 3 sweeps, as the prototype does).
PACK_TOLERANCE = {"vectorized": 1.5, "sequential": 2.6}

DENSITY = {"paper": lambda n: 100.0 * math.sqrt(n / 10), "crowded": lambda n: 100.0 * math.sqrt(n / 100)}


# ------------------------------------------------------------------ reference
def reference_step(positions, velocities, actions, cfg: WorldConfig):
    """The world step (velocity, move, walls, body exclusion) as plain loops over agents and pairs."""
    n, side, gap = len(positions), cfg.arena_size, cfg.min_distance
    x = [[float(p[0]), float(p[1])] for p in positions]
    v = [[float(q[0]), float(q[1])] for q in velocities]

    def clamp(k: int) -> None:
        for axis in (0, 1):
            if x[k][axis] < 0.0 or x[k][axis] > side:
                x[k][axis] = min(max(x[k][axis], 0.0), side)
                v[k][axis] *= cfg.wall_bounce

    for k in range(n):
        hold, left, right, down, up = (float(a) for a in actions[k])
        u = (right - left, up - down)
        for axis in (0, 1):
            v[k][axis] = cfg.velocity_retention * v[k][axis] + cfg.accel_gain * u[axis]
        # Products, not ``** 2``: Python's float power is C's pow, which can differ from x·x in the last bit.
        speed = math.sqrt(v[k][0] * v[k][0] + v[k][1] * v[k][1])
        if speed > cfg.max_speed:
            v[k] = [v[k][0] * (cfg.max_speed / speed), v[k][1] * (cfg.max_speed / speed)]
        x[k] = [x[k][0] + v[k][0], x[k][1] + v[k][1]]
        clamp(k)
    for _ in range(cfg.exclusion_sweeps):
        pairs = [
            (i, j)
            for i in range(n)
            for j in range(i + 1, n)
            if (x[i][0] - x[j][0]) * (x[i][0] - x[j][0]) + (x[i][1] - x[j][1]) * (x[i][1] - x[j][1]) < gap * gap
        ]
        if not pairs:
            break
        shift = [[0.0, 0.0] for _ in range(n)]
        count = [0] * n
        for i, j in pairs:
            dx, dy = x[i][0] - x[j][0], x[i][1] - x[j][1]
            dist = math.sqrt(dx * dx + dy * dy)
            normal = (dx / dist, dy / dist) if dist > 1e-12 else (-1.0, 0.0)
            half = 0.5 * (gap - dist)
            for axis in (0, 1):
                shift[i][axis] += normal[axis] * half
                shift[j][axis] -= normal[axis] * half
            count[i] += 1
            count[j] += 1
        for k in range(n):
            x[k] = [x[k][0] + shift[k][0], x[k][1] + shift[k][1]]
            factor = cfg.push_velocity_factor ** count[k]
            v[k] = [v[k][0] * factor, v[k][1] * factor]
            clamp(k)
    return np.array(x), np.array(v)


def reference_peers(positions, radius: float, k: int):
    """The ``k`` nearest peers within ``radius`` (inclusive), ties by index: one agent at a time."""
    n = len(positions)
    index, mask = np.zeros((n, k), dtype=int), np.zeros((n, k), dtype=bool)
    others = np.arange(n)
    for i in range(n):
        dx, dy = positions[:, 0] - positions[i, 0], positions[:, 1] - positions[i, 1]
        d2 = dx * dx + dy * dy
        found = np.flatnonzero((d2 <= radius * radius) & (others != i))
        nearest = found[np.lexsort((found, d2[found]))][:k]
        index[i, : len(nearest)], mask[i, : len(nearest)] = nearest, True
    return index, mask


def random_state(rng: np.random.Generator, n: int, side: float, speed: float = 4.0):
    """Positions uniform over the arena (overlaps allowed), velocities up to ``speed``."""
    x = rng.uniform(0.0, side, size=(n, 2))
    v = rng.uniform(-speed, speed, size=(n, 2))
    a = rng.random((n, 5))
    return x, v, a


def min_pair_distance(x: np.ndarray) -> float:
    d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    return float((d + np.diag(np.full(len(x), np.inf))).min())


# --------------------------------------------------------- against reference
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 12])
def test_step_matches_loop_reference(n: int) -> None:
    rng = np.random.default_rng(n)
    for side in (12.0, 25.0, 60.0):
        cfg = WorldConfig(n_agents=1, arena_size=side, exclusion="vectorized")  # the step does not check n_agents
        for _ in range(40):
            x, v, a = random_state(rng, n, side)
            got_x, got_v = core.step_dynamics(x, v, a, cfg)
            ref_x, ref_v = reference_step(x, v, a, cfg)
            np.testing.assert_allclose(got_x, ref_x, rtol=0, atol=1e-12)
            np.testing.assert_allclose(got_v, ref_v, rtol=0, atol=1e-12)


def test_step_matches_reference_on_the_kd_tree_path() -> None:
    """Above ``DENSE_MAX`` agents neighbourhoods come from a KD-tree; same results."""
    rng = np.random.default_rng(7)
    n = core.DENSE_MAX + 40
    cfg = WorldConfig(n_agents=n, arena_size=100.0 * math.sqrt(n / 100), exclusion="vectorized")
    for _ in range(2):
        x, v, a = random_state(rng, n, cfg.arena_size)
        got_x, got_v = core.step_dynamics(x, v, a, cfg)
        ref_x, ref_v = reference_step(x, v, a, cfg)
        np.testing.assert_allclose(got_x, ref_x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got_v, ref_v, rtol=0, atol=1e-12)


def test_coincident_agents_separate_along_x() -> None:
    cfg = WorldConfig(exclusion="vectorized")
    x = np.array([[50.0, 50.0], [50.0, 50.0], [10.0, 10.0]])
    got_x, got_v = core.step_dynamics(x, np.zeros((3, 2)), np.zeros((3, 5)), cfg)
    np.testing.assert_allclose(got_x[:2], [[48.0, 50.0], [52.0, 50.0]], atol=1e-12)
    np.testing.assert_allclose(got_x, reference_step(x, np.zeros((3, 2)), np.zeros((3, 5)), cfg)[0], atol=1e-12)


def test_sweep_count_is_a_parameter() -> None:
    rng = np.random.default_rng(3)
    for sweeps in (0, 1, 5):
        cfg = WorldConfig(exclusion_sweeps=sweeps, exclusion="vectorized")
        x, v, a = random_state(rng, 12, 20.0)
        got = core.step_dynamics(x, v, a, cfg)
        ref = reference_step(x, v, a, cfg)
        np.testing.assert_allclose(got[0], ref[0], atol=1e-12)
        np.testing.assert_allclose(got[1], ref[1], atol=1e-12)


@pytest.mark.parametrize(("n", "side"), [(6, 30.0), (60, 80.0), (300, 180.0), (900, 145.0)])
def test_nearest_peers_match_brute_force(n: int, side: float) -> None:
    """Both selection paths (one lexsort for few links, CSR rows for many) and exact ties."""
    rng = np.random.default_rng(n)
    clouds = [rng.uniform(0, side, size=(n, 2))]
    g = int(math.ceil(math.sqrt(n)))
    lattice = np.stack(np.meshgrid(np.arange(g), np.arange(g)), -1).reshape(-1, 2)[:n] * 5.0
    clouds.append(lattice)  # many exactly equidistant peers: ties must go by index
    for x in clouds:
        got = core.nearest_peers(x, 15.0, 8)
        ref = reference_peers(x, 15.0, 8)
        np.testing.assert_array_equal(got[1], ref[1])
        np.testing.assert_array_equal(got[0], ref[0])


def test_observations_match_loop_reference() -> None:
    rng = np.random.default_rng(5)
    cfg = WorldConfig(n_agents=40, arena_size=60.0)
    x, v, _ = random_state(rng, 40, 60.0)
    targets = rng.uniform(0, 60, size=(3, 2))
    obs = core.build_observations(x, v, targets, cfg)
    index, mask = reference_peers(x, cfg.sense_radius, cfg.k_max)
    layout = core.observation_layout(3, cfg.k_max)
    assert obs.dtype == np.float32 and obs.shape == (40, 4 + 6 + 24)
    for i in range(40):
        expect_peers = [x[index[i, s]] - x[i] if mask[i, s] else np.zeros(2) for s in range(cfg.k_max)]
        np.testing.assert_array_equal(obs[i, layout["position"]], x[i].astype(np.float32))
        np.testing.assert_array_equal(obs[i, layout["velocity"]], v[i].astype(np.float32))
        np.testing.assert_array_equal(obs[i, layout["targets"]], (targets - x[i]).ravel().astype(np.float32))
        np.testing.assert_array_equal(obs[i, layout["peers"]], np.ravel(expect_peers).astype(np.float32))
        np.testing.assert_array_equal(obs[i, layout["peer_mask"]], mask[i].astype(np.float32))


def test_env_fast_path_matches_the_pure_functions() -> None:
    """``step_arrays`` shares one neighbourhood query per step; it must not change results."""
    for n, side in ((10, 40.0), (400, 200.0)):
        env = spin_envs.make("spin/MultiGoal-v0", n_agents=n, arena_size=side).unwrapped
        env.reset_arrays(seed=1)
        rng = np.random.default_rng(1)
        for _ in range(30):
            x, v = env.positions, env.velocities
            a = rng.random((n, 5))
            obs, _, _ = env.step_arrays(a)
            ex, ev = core.step_dynamics(x, v, a, env.config)
            np.testing.assert_array_equal(env.positions, ex)
            np.testing.assert_array_equal(env.velocities, ev)
            np.testing.assert_array_equal(obs, core.build_observations(ex, ev, env.targets, env.config))


# ------------------------------------------------------------------ invariants
@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 48),
    density=st.sampled_from(sorted(DENSITY)),
    env_id=st.sampled_from(sorted(spin_envs.REGISTRY)),
    exclusion=st.sampled_from(["sequential", "vectorized"]),
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_invariants_after_a_step_from_a_valid_state(
    n: int, density: str, env_id: str, exclusion: str, seed: int, data
) -> None:
    side = DENSITY[density](n)
    env = spin_envs.make(env_id, n_agents=n, arena_size=side, exclusion=exclusion).unwrapped
    rng = np.random.default_rng(seed)
    x = core.sample_start(rng, env.config)
    speed, angle = rng.uniform(0, 2.6, n), rng.uniform(0, 2 * np.pi, n)
    v = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=1)
    actions = data.draw(arrays(np.float64, (n, 5), elements=st.floats(0.0, 1.0)))
    env.reset(seed=seed, options={"positions": x, "velocities": v})
    obs, _, truncated = env.step_arrays(actions)
    pos, vel = env.positions, env.velocities
    assert ((pos >= 0) & (pos <= side)).all()
    assert (np.linalg.norm(vel, axis=1) <= 2.6 + 1e-12).all()
    assert min_pair_distance(pos) >= 4.0 - STEP_TOLERANCE
    space = env.observation_space("agent_0")
    assert all(space.contains(row) for row in obs)
    assert env.state_space.contains(env.state())
    assert truncated is False


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 30),
    side=st.floats(10.0, 120.0),
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_arena_and_speed_hold_from_any_state(n: int, side: float, seed: int, data) -> None:
    """Bounce and pushes only shrink speeds and every agent ends inside, even from overlaps."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, side, size=(n, 2))
    speed, angle = rng.uniform(0, 2.6, n), rng.uniform(0, 2 * np.pi, n)
    v = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=1)
    actions = data.draw(arrays(np.float64, (n, 5), elements=st.floats(0.0, 1.0)))
    cfg = WorldConfig(n_agents=1, arena_size=side)
    new_x, new_v = core.step_dynamics(x, v, actions, cfg)
    assert ((new_x >= 0) & (new_x <= side)).all()
    assert (np.linalg.norm(new_v, axis=1) <= 2.6 + 1e-12).all()


def hex_pack(rings: int) -> np.ndarray:
    cells = [(q, r) for q in range(-rings, rings + 1) for r in range(-rings, rings + 1) if abs(q + r) <= rings]
    return np.array([[4.0 * (q + r / 2), 4.0 * r * math.sqrt(3) / 2] for q, r in cells])


@pytest.mark.parametrize("exclusion", sorted(PACK_TOLERANCE))
@pytest.mark.parametrize("rings", [2, 3, 5])
def test_penetration_bound_for_a_converging_hexagonal_pack(rings: int, exclusion: str) -> None:
    """Touching agents (every neighbour exactly 4 apart) all rushing to the centre."""
    pack = hex_pack(rings)
    n = len(pack)
    cfg = WorldConfig(n_agents=n, arena_size=400.0, exclusion=exclusion)
    inward = -pack / np.maximum(np.linalg.norm(pack, axis=1, keepdims=True), 1e-12)
    push = np.zeros((n, 5))
    push[:, 2], push[:, 1] = inward[:, 0].clip(0), (-inward[:, 0]).clip(0)
    push[:, 4], push[:, 3] = inward[:, 1].clip(0), (-inward[:, 1]).clip(0)
    worst = np.inf
    for speed in np.linspace(0.5, 2.6, 8):
        x, _ = core.step_dynamics(pack + 200.0, speed * inward, push, cfg)
        worst = min(worst, min_pair_distance(x))
    assert worst >= 4.0 - PACK_TOLERANCE[exclusion]


@pytest.mark.parametrize("density", sorted(DENSITY))
def test_random_episode_keeps_the_tolerance(density: str) -> None:
    n = 100
    env = spin_envs.make("spin/Coverage-v0", n_agents=n, arena_size=DENSITY[density](n)).unwrapped
    env.reset_arrays(seed=0)
    rng = np.random.default_rng(0)
    truncated, worst = False, np.inf
    while not truncated:
        _, _, truncated = env.step_arrays(rng.random((n, 5)))
        worst = min(worst, min_pair_distance(env.positions))
    assert worst >= 4.0 - STEP_TOLERANCE


def test_start_positions_are_valid(env_id: str) -> None:
    for n, side in ((10, 100.0), (100, 100.0), (1000, 1000.0)):
        env = spin_envs.make(env_id, n_agents=n, arena_size=side).unwrapped
        env.reset(seed=n)
        x = env.positions
        assert ((x >= 2.0) & (x <= side - 2.0)).all()
        assert min_pair_distance(x) >= 4.0
        assert (env.velocities == 0).all()
