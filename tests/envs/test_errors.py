"""Bad actions, bad configs and bad reset options raise errors that say what is wrong;
``reset(options=...)`` reproduces a given state; ``render`` returns frames."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import spin_envs
from spin_envs.config import CoverageConfig, MultiGoalConfig, TrackingConfig, WorldConfig
from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise


def fresh(env_id: str = "spin/Tracking-v0", **kw):
    env = spin_envs.make(env_id, **kw)
    env.reset(seed=0)
    return env


def ok_actions(env) -> dict[str, np.ndarray]:
    return {a: np.full(5, 0.5, np.float32) for a in env.agents}


# --------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(env_id: str, bad: float) -> None:
    env = fresh(env_id)
    actions = ok_actions(env)
    actions["agent_7"] = np.array([0.1, bad, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match=r"agent_7.*NaN or inf"):
        env.step(actions)


@pytest.mark.parametrize("shape", [(4,), (6,), (5, 1), (1, 5), ()])
def test_wrong_shape_names_the_agent(shape: tuple[int, ...]) -> None:
    env = fresh()
    actions = ok_actions(env)
    actions["agent_3"] = np.zeros(shape)
    with pytest.raises(ValueError, match=r"agent_3 has shape .*expected \(5,\)"):
        env.step(actions)


def test_same_wrong_shape_for_everyone_still_names_an_agent() -> None:
    env = fresh()
    with pytest.raises(ValueError, match=r"agent_0 has shape \(4,\)"):
        env.step({a: np.zeros(4) for a in env.agents})


def test_non_numeric_action_names_the_agent() -> None:
    env = fresh()
    actions = ok_actions(env)
    actions["agent_2"] = ["a", "b", "c", "d", "e"]
    with pytest.raises(ValueError, match="agent_2 is not numeric"):
        env.step(actions)


def test_missing_and_unknown_agents() -> None:
    env = fresh()
    actions = ok_actions(env)
    del actions["agent_4"]
    with pytest.raises(ValueError, match=r"missing \['agent_4'\]"):
        env.step(actions)
    actions = ok_actions(env)
    actions["agent_99"] = np.zeros(5)
    with pytest.raises(ValueError, match=r"unknown \['agent_99'\]"):
        env.step(actions)
    with pytest.raises(ValueError, match="dict keyed by agent"):
        env.step(np.zeros((10, 5)))


def test_out_of_range_actions_are_clipped() -> None:
    env, ref = fresh(), fresh()
    wild = {a: np.array([2.0, -1.0, 3.0, -0.5, 1.5]) for a in env.agents}
    clipped = {a: np.clip(v, 0, 1) for a, v in wild.items()}
    obs, *_ = env.step(wild)
    obs_ref, *_ = ref.step(clipped)
    for a in env.possible_agents:
        np.testing.assert_array_equal(obs[a], obs_ref[a])


def test_out_of_range_actions_raise_when_strict() -> None:
    env = fresh(strict_actions=True)
    actions = ok_actions(env)
    actions["agent_5"] = np.array([0.0, 0.0, 1.0001, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"agent_5.*strict_actions=True"):
        env.step(actions)
    base = env.unwrapped
    with pytest.raises(ValueError, match=r"agent_1.*strict_actions=True"):
        base.step_arrays(np.vstack([np.zeros(5), -np.ones(5), np.zeros((8, 5))]))


def test_batched_path_checks_too() -> None:
    base = fresh().unwrapped
    with pytest.raises(ValueError, match=r"shape \(10, 4\): expected \(10, 5\)"):
        base.step_arrays(np.zeros((10, 4)))
    bad = np.zeros((10, 5))
    bad[6, 2] = np.nan
    with pytest.raises(ValueError, match="agent_6"):
        base.step_arrays(bad)


def test_gymnasium_view_checks_actions() -> None:
    env = gymnasium.make("spin/Tracking-v0")
    env.reset(seed=0)
    bad = np.zeros((10, 5), np.float32)
    bad[8, 0] = np.inf
    with pytest.raises(ValueError, match="agent_8"):
        env.step(bad)


def test_step_before_reset_and_after_truncation(env_id: str, stress: dict[str, float]) -> None:
    # Two-step episodes; a delay may be at most the episode's length.
    short = {**stress, "max_cycles": 2, "obs_delay": min(stress.get("obs_delay", 0), 2)}
    env = spin_envs.make(env_id, **short)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: np.zeros(5) for a in env.possible_agents})
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step_arrays(np.zeros((10, 5)))
    env.reset(seed=0)
    for _ in range(2):
        env.step({a: np.zeros(5) for a in env.possible_agents})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: np.zeros(5) for a in env.possible_agents})
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step_arrays(np.zeros((10, 5)))
    env.reset()
    env.step({a: np.zeros(5) for a in env.possible_agents})  # fine again


def test_gymnasium_view_after_truncation() -> None:
    env = gymnasium.make("spin/Coverage-v0", max_cycles=1).unwrapped
    env.reset(seed=0)
    *_, truncated, _ = env.step(np.zeros((10, 5), np.float32))
    assert truncated is True
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((10, 5), np.float32))


# --------------------------------------------------------------------- configs
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_agents", 0),
        ("n_agents", -3),
        ("n_agents", 2.5),
        ("n_agents", True),
        ("n_agents", 400),  # too many for a 100 × 100 arena
        ("arena_size", 0.0),
        ("arena_size", -10.0),
        ("arena_size", float("nan")),
        ("arena_size", float("inf")),
        ("max_cycles", 0),
        ("body_radius", -1.0),
        ("sense_radius", 0.0),
        ("sense_radius", -5.0),
        ("k_max", -1),
        ("velocity_retention", 1.5),
        ("accel_gain", -1.0),
        ("max_speed", 0.0),
        ("wall_bounce", 0.5),
        ("push_velocity_factor", 2.0),
        ("exclusion_sweeps", -1),
        ("start_margin", 60.0),
        ("reward_mode", "dense"),
    ],
)
def test_invalid_config_names_the_parameter(env_id: str, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        spin_envs.make(env_id, **{field: value})


@pytest.mark.parametrize("config_cls", [WorldConfig, TrackingConfig, CoverageConfig, MultiGoalConfig])
def test_configs_are_frozen_with_paper_defaults(config_cls: type) -> None:
    cfg = config_cls()
    assert (cfg.n_agents, cfg.arena_size, cfg.max_cycles, cfg.body_radius) == (10, 100.0, 120, 2.0)
    assert (cfg.sense_radius, cfg.k_max, cfg.max_speed, cfg.exclusion_sweeps) == (15.0, 8, 2.6, 3)
    with pytest.raises(AttributeError):
        cfg.n_agents = 3  # type: ignore[misc]


def test_scenario_specific_config_checks() -> None:
    with pytest.raises(ValueError, match="n_goals"):
        spin_envs.make("spin/MultiGoal-v0", n_goals=5)
    with pytest.raises(TypeError, match="n_goals"):
        spin_envs.make("spin/Tracking-v0", n_goals=2)  # not a Tracking field


def test_config_object_and_overrides() -> None:
    env = spin_envs.make("spin/Coverage-v0", config=CoverageConfig(n_agents=12), jitter=0.0)
    assert env.config.n_agents == 12 and env.config.jitter == 0.0
    with pytest.raises(TypeError, match="CoverageConfig"):
        spin_envs.make("spin/Coverage-v0", config=TrackingConfig())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"noise_sigma": -1.0}, "noise_sigma"),
        ({"dropout_rate": -0.1}, "dropout_rate"),
        ({"dropout_rate": 1.5}, "rate"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_invalid_make_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        spin_envs.make("spin/Tracking-v0", **kwargs)


def test_wrappers_validate_their_arguments() -> None:
    env = spin_envs.make("spin/Tracking-v0")
    with pytest.raises(ValueError, match="sigma"):
        GaussianObservationNoise(env, float("nan"))
    with pytest.raises(ValueError, match="rate"):
        CoordinateDropout(env, 2.0)
    from pettingzoo import ParallelEnv

    class Other(ParallelEnv):
        possible_agents = ["a"]
        metadata: dict = {}

    with pytest.raises(TypeError, match="spin_envs"):
        GaussianObservationNoise(Other(), 1.0)


def test_observation_and_action_space_reject_unknown_agents() -> None:
    env = spin_envs.make("spin/Tracking-v0")
    with pytest.raises(KeyError, match="agent_10"):
        env.observation_space("agent_10")
    with pytest.raises(KeyError, match="bob"):
        env.action_space("bob")
    with pytest.raises(ValueError, match="max_cycles"):
        env.max_cycles = 0


# --------------------------------------------------------------- reset options
def test_reset_options_reproduce_a_state(env_id: str) -> None:
    env = spin_envs.make(env_id).unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(7):
        env.step_arrays(rng.random((10, 5)))
    snapshot = {"positions": env.positions, "velocities": env.velocities, "targets": env.targets}
    obs_then, state_then = env.world.obs[0].copy(), env.state()
    actions = rng.random((15, 10, 5))
    future = [env.step_arrays(a)[0].copy() for a in actions]

    clone = spin_envs.make(env_id).unwrapped
    obs, _ = clone.reset(seed=99, options=snapshot)
    np.testing.assert_array_equal(clone.positions, snapshot["positions"])
    np.testing.assert_array_equal(clone.velocities, snapshot["velocities"])
    np.testing.assert_array_equal(clone.targets, snapshot["targets"])
    np.testing.assert_array_equal(np.stack([obs[a] for a in clone.possible_agents]), obs_then)
    np.testing.assert_array_equal(clone.state()[:-1], state_then[:-1])  # the clock restarts at 0
    if env_id != "spin/Tracking-v0":  # static targets: the whole future is the same
        for a, expect in zip(actions, future, strict=True):
            np.testing.assert_array_equal(clone.step_arrays(a)[0], expect)


def test_reset_options_partial() -> None:
    env = spin_envs.make("spin/MultiGoal-v0").unwrapped
    env.reset(seed=1)
    sampled = env.positions
    env.reset(seed=1, options={"velocities": np.ones((10, 2))})
    np.testing.assert_array_equal(env.positions, sampled)  # the rest is still sampled from the seed
    np.testing.assert_array_equal(env.velocities, np.ones((10, 2)))


def test_tracking_target_option_fixes_the_start_of_the_path() -> None:
    env = spin_envs.make("spin/Tracking-v0").unwrapped
    env.reset(seed=0, options={"targets": [[40.0, 60.0]]})
    np.testing.assert_allclose(env.targets, [[40.0, 60.0]])
    env.step_arrays(np.zeros((10, 5)))
    assert not np.allclose(env.targets, [[40.0, 60.0]])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"positions": np.zeros((9, 2))}, r"positions.*shape \(9, 2\).*expected \(10, 2\)"),
        ({"positions": np.zeros((10, 3))}, r"positions.*expected \(10, 2\)"),
        ({"positions": np.full((10, 2), 101.0)}, r"positions.*outside the arena"),
        ({"positions": np.full((10, 2), -0.1)}, r"positions.*outside the arena"),
        ({"positions": np.full((10, 2), np.nan)}, r"positions.*NaN"),
        ({"velocities": np.zeros(20)}, r"velocities.*shape"),
        ({"velocities": np.full((10, 2), np.inf)}, r"velocities.*NaN or inf"),
        ({"targets": np.zeros((2, 2))}, r"targets.*expected \(1, 2\)"),
        ({"targets": [[150.0, 50.0]]}, r"targets.*outside the arena"),
    ],
)
def test_bad_reset_options(options: dict, match: str) -> None:
    env = spin_envs.make("spin/Tracking-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_unknown_reset_option_warns() -> None:
    env = spin_envs.make("spin/Tracking-v0")
    with pytest.warns(UserWarning, match="position"):
        env.reset(seed=0, options={"position": np.zeros((10, 2))})


# ---------------------------------------------------------------------- render
@pytest.mark.slow
def test_render_rgb_array(env_id: str) -> None:
    env = spin_envs.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.full(5, 0.5) for a in env.agents})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] == frame.shape[1] >= 200
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # background, walls, agents, targets
    env.close()


@pytest.mark.parametrize("overrides", [{"n_agents": 1}, {"k_max": 0}, {"n_agents": 400, "arena_size": 400.0}])
def test_render_edge_cases(overrides: dict) -> None:
    env = spin_envs.make("spin/MultiGoal-v0", render_mode="rgb_array", **overrides)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 480, 3)


def test_stress_wrappers_render_with_a_mode() -> None:
    env = spin_envs.make("spin/Tracking-v0", noise_sigma=1.0, dropout_rate=0.2)  # two stacked wrappers
    env.reset(seed=0)
    assert env.render() is None  # no render_mode
    frame = env.render("rgb_array")  # the older signature RLlib calls
    assert frame.dtype == np.uint8 and frame.ndim == 3
    np.testing.assert_array_equal(frame, env.unwrapped.render("rgb_array"))
    with pytest.raises(ValueError, match="mode='bogus' is invalid"):
        env.render("bogus")


def test_render_through_gymnasium_and_none_mode() -> None:
    env = gymnasium.make("spin/Coverage-v0", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().dtype == np.uint8
    plain = spin_envs.make("spin/Coverage-v0")
    plain.reset(seed=0)
    assert plain.render() is None


def test_action_dict_order_does_not_matter() -> None:
    """A dict in another key order, or with equal but distinct key strings, steps the same."""
    rng = np.random.default_rng(0)
    a, b = spin_envs.make("spin/MultiGoal-v0", n_agents=80), spin_envs.make("spin/MultiGoal-v0", n_agents=80)
    a.reset(seed=3)
    b.reset(seed=3)
    for _ in range(5):
        acts = {agent: rng.random(5) for agent in a.agents}
        shuffled = {"".join(list(k)): acts[k] for k in reversed(a.agents)}  # new string objects, reversed
        out_a, out_b = a.step(acts), b.step(shuffled)
        for agent in a.agents:
            np.testing.assert_array_equal(out_a[0][agent], out_b[0][agent])


def test_actions_of_mixed_types_step_like_the_stacked_array() -> None:
    """Rows given as float32, float64, integer and bool arrays, lists and tuples are joined
    into the same float64 actions as ``np.stack`` would give."""
    rng = np.random.default_rng(4)
    batch = rng.random((12, 5))
    makers = [
        lambda r: r.astype(np.float32),
        lambda r: r,
        lambda r: r.tolist(),
        lambda r: tuple(r.tolist()),
        lambda r: (r > 0.5).astype(np.int64),
        lambda r: r > 0.5,
    ]
    rows = [makers[i % len(makers)](batch[i]) for i in range(12)]
    want = np.stack([np.asarray(r, dtype=np.float64) for r in rows])
    by_dict, by_array = fresh(n_agents=12), fresh(n_agents=12)
    obs, *_ = by_dict.step(dict(zip(by_dict.agents, rows, strict=True)))
    ref, _, _ = by_array.unwrapped.step_arrays(want)
    np.testing.assert_array_equal(np.stack([obs[a] for a in by_dict.agents]), ref)
    np.testing.assert_array_equal(by_dict.positions, by_array.positions)
