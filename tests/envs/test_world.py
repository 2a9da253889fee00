"""The batched world: every copy is the single env with the matching seed, and its vector API.

Copy ``e`` of ``make_vec(id, num_envs=E)`` reset with seed ``s`` must play exactly the episode
of ``make(id)`` reset with seed ``s + e``, step for step, across truncations and autoresets,
with the stress options on, in both exclusion modes.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import spin_envs
from spin_envs.world import BatchedWorld

SCENARIOS = ["spin/Tracking-v0", "spin/Coverage-v0", "spin/MultiGoal-v0"]
STRESS = [{}, {"noise_sigma": 2.0}, {"dropout_rate": 0.3}, {"noise_sigma": 1.0, "dropout_rate": 0.2}]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", SCENARIOS)
@pytest.mark.parametrize("exclusion", ["sequential", "vectorized"])
@pytest.mark.parametrize("stress", STRESS, ids=["plain", "noise", "dropout", "both"])
def test_every_copy_is_the_single_env_with_the_matching_seed(env_id: str, exclusion: str, stress: dict) -> None:
    e, horizon, seed = 3, 7, 40
    # A dense, small arena so that body exclusion acts on most steps.
    cfg = {"n_agents": 12, "arena_size": 40.0, "max_cycles": horizon, "exclusion": exclusion}
    vec = spin_envs.make_vec(env_id, num_envs=e, **cfg, **stress)
    singles = [spin_envs.make(env_id, **cfg, **stress) for _ in range(e)]
    obs, _ = vec.reset(seed=seed)
    ref = [env.reset(seed=seed + k)[0] for k, env in enumerate(singles)]
    rng = np.random.default_rng(1)
    pending = np.zeros(e, bool)
    for _ in range(2 * horizon + 3):  # two episodes and an autoreset in each copy
        for k, env in enumerate(singles):
            np.testing.assert_array_equal(obs[k], np.stack([ref[k][a] for a in env.possible_agents]))
        actions = rng.random((e, 12, 5)).astype(np.float32)
        obs, reward, terminated, truncated, _ = vec.step(actions)
        assert not terminated.any()
        for k, env in enumerate(singles):
            if pending[k]:  # next-step autoreset: the single env starts its next episode unseeded
                ref[k], _ = env.reset()
                assert reward[k] == 0.0 and not truncated[k]
                continue
            ref[k], rewards, _, truncs, _ = env.step(dict(zip(env.possible_agents, actions[k], strict=True)))
            assert reward[k] == rewards["agent_0"]
            assert truncated[k] == truncs["agent_0"]
        pending = truncated.copy()


def test_gymnasium_make_vec_gives_the_batched_vector_env() -> None:
    vec = gymnasium.make_vec("spin/Coverage-v0", num_envs=5, vectorization_mode="vector_entry_point", n_agents=7)
    assert isinstance(vec, gymnasium.vector.VectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=0)
    assert obs.shape == (5, 7, 4 + 18 + 24) and obs.dtype == np.float32
    assert vec.observation_space.contains(obs)
    assert vec.single_action_space.shape == (7, 5) and vec.action_space.shape == (5, 7, 5)
    obs, reward, terminated, truncated, _ = vec.step(vec.action_space.sample())
    assert reward.shape == terminated.shape == truncated.shape == (5,)
    assert vec.observation_space.contains(obs)
    # Distinct seeds per copy: the copies start apart.
    assert not np.array_equal(obs[0], obs[1])


def test_same_step_autoreset_hands_back_the_final_observation() -> None:
    vec = spin_envs.make_vec("tracking", num_envs=2, max_cycles=3, autoreset_mode="same_step")
    single = spin_envs.make("tracking", max_cycles=3).unwrapped
    vec.reset(seed=9)
    single.reset_arrays(seed=9)
    actions = np.full((2, 10, 5), 0.5)
    for _ in range(3):
        obs, _, _, truncated, infos = vec.step(actions)
        last, _, done = single.step_arrays(actions[0])
    assert truncated.all() and done
    np.testing.assert_array_equal(infos["final_obs"][0], last)
    assert infos["_final_obs"].all()
    np.testing.assert_array_equal(obs[0], single.reset_arrays())  # reset within the same step


def test_reset_mask_resets_only_the_chosen_copies() -> None:
    vec = spin_envs.make_vec("multi_goal", num_envs=3)
    obs, _ = vec.reset(seed=1)
    vec.step(np.full((3, 10, 5), 0.3))
    before = vec.world.positions.copy()
    obs, _ = vec.reset(seed=[None, 5, None], options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(vec.world.positions[[0, 2]], before[[0, 2]])
    np.testing.assert_array_equal(obs[1], spin_envs.make("multi_goal").unwrapped.reset_arrays(seed=5))
    assert vec.world.t.tolist() == [1, 0, 1]


def test_bad_actions_name_the_copy_and_the_agent() -> None:
    vec = spin_envs.make_vec("tracking", num_envs=4)
    with pytest.raises(RuntimeError, match="copy 0 before reset"):
        vec.step(np.zeros((4, 10, 5)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4, 10, 4\): expected \(4, 10, 5\)"):
        vec.step(np.zeros((4, 10, 4)))
    bad = np.zeros((4, 10, 5))
    bad[2, 7, 1] = np.nan
    with pytest.raises(ValueError, match="copy 2, agent_7 contains NaN"):
        vec.step(bad)
    with pytest.raises(ValueError, match="copy 0, agent_0 is complex"):
        vec.step(np.zeros((4, 10, 5)) + 1j)
    with pytest.raises(ValueError, match="ragged|dtype"):
        vec.step([[[0.0] * 5] * 10] * 3 + [[[0.0] * 4] * 10])
    strict = spin_envs.make_vec("tracking", num_envs=2, strict_actions=True)
    strict.reset(seed=0)
    over = np.zeros((2, 10, 5))
    over[1, 3, 4] = 1.5
    with pytest.raises(ValueError, match="copy 1, agent_3 .*strict_actions=True"):
        strict.step(over)


def test_vector_options_are_validated() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        spin_envs.make_vec("tracking", num_envs=0)
    with pytest.raises(ValueError, match="noise_sigma"):
        spin_envs.make_vec("tracking", num_envs=2, noise_sigma=float("nan"))
    with pytest.raises(ValueError, match="autoreset_mode"):
        spin_envs.make_vec("tracking", num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(TypeError, match="unknown option"):
        spin_envs.make_vec("tracking", num_envs=2, n_agent=3)
    vec = spin_envs.make_vec("tracking", num_envs=2)
    with pytest.raises(ValueError, match="seed has 3 entries"):
        vec.reset(seed=[1, 2, 3])


@pytest.mark.parametrize("env_id", SCENARIOS)
def test_a_recorded_target_path_is_replayed(env_id: str) -> None:
    env = spin_envs.make(env_id, max_cycles=5).unwrapped
    m = env.n_targets
    path = 20.0 + 0.5 * np.arange(6 * m * 2, dtype=float).reshape(6, m, 2)
    env.reset(seed=0, options={"target_path": path})
    seen = [env.targets]
    for _ in range(5):
        env.step_arrays(np.full((10, 5), 0.5))
        seen.append(env.targets)
    np.testing.assert_array_equal(np.stack(seen), path)
    env.reset(seed=0)  # a later reset without the option moves the targets as the scenario says
    env.step_arrays(np.full((10, 5), 0.5))
    assert not np.array_equal(env.targets, path[1])


def test_reset_refuses_bad_starts() -> None:
    env = spin_envs.make("tracking").unwrapped
    start = np.column_stack([np.linspace(10, 90, 10), np.full(10, 50.0)])
    env.reset(seed=0, options={"positions": start})
    touching = start.copy()
    touching[3] = touching[2] + [1.0, 0.0]
    with pytest.raises(ValueError, match="overlapping bodies: agent_2 and agent_3"):
        env.reset(seed=0, options={"positions": touching})
    with pytest.raises(ValueError, match="agent_4 at speed"):
        env.reset(seed=0, options={"velocities": np.eye(10, 2) * 0 + np.where(np.arange(10)[:, None] == 4, 9.0, 0.0)})
    with pytest.raises(ValueError, match="target_path.*expected \\(121, 1, 2\\)"):
        env.reset(seed=0, options={"target_path": np.zeros((5, 1, 2))})
    with pytest.raises(ValueError, match="both 'targets' and 'target_path'"):
        env.reset(seed=0, options={"targets": [[50.0, 50.0]], "target_path": np.full((121, 1, 2), 50.0)})


def test_world_copies_are_independent_of_their_neighbours() -> None:
    """Resetting or stepping other copies never changes a copy's trajectory."""
    cfg = spin_envs.make("coverage").unwrapped.config
    scenario = spin_envs.get_scenario("coverage")
    wide, narrow = BatchedWorld(scenario, cfg, 6), BatchedWorld(scenario, cfg, 1)
    wide.reset(seeds=list(range(6)))
    narrow.reset(seeds=[4])
    rng = np.random.default_rng(0)
    for _ in range(10):
        actions = rng.random((6, 10, 5))
        wide.step(actions)
        narrow.step(actions[4:5])
    np.testing.assert_array_equal(wide.positions[4], narrow.positions[0])
    np.testing.assert_array_equal(wide.obs[4], narrow.obs[0])


def test_unknown_ids_suggest_the_closest() -> None:
    with pytest.raises(ValueError, match="Did you mean 'spin/Tracking-v0'"):
        spin_envs.make("spin/Traking-v0")


def test_observations_handed_out_never_change_afterwards() -> None:
    env = spin_envs.make("tracking")
    obs, _ = env.reset(seed=0)
    kept = {a: o.copy() for a, o in obs.items()}
    arrays = env.unwrapped.step_arrays(np.full((10, 5), 0.5))[0]
    kept_arrays = arrays.copy()
    env.step({a: np.full(5, 0.9, np.float32) for a in env.agents})
    for a in obs:
        np.testing.assert_array_equal(obs[a], kept[a])
    np.testing.assert_array_equal(arrays, kept_arrays)
    vec = spin_envs.make_vec("tracking", num_envs=2, max_cycles=2)
    first, _ = vec.reset(seed=0)
    seen = vec.step(np.full((2, 10, 5), 0.5))[0]
    snapshot = seen.copy()
    vec.step(np.full((2, 10, 5), 0.7))
    vec.step(np.full((2, 10, 5), 0.7))  # autoreset of both copies
    np.testing.assert_array_equal(seen, snapshot)
