"""The env's guards from the refusing side with their exact messages, and every bound tested on the
bound and one float step either side: config fields, ``reset`` options, actions, stress options,
the vector env's arguments."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest

import spin_envs
from spin_envs.config import (
    MAX_ENV_BYTES,
    MAX_START_PACKING,
    CoverageConfig,
    MultiGoalConfig,
    TrackingConfig,
    WorldConfig,
)
from spin_envs.wrappers import CoordinateDropout, GaussianObservationNoise, stress_layers


def up(x: float) -> float:
    return math.nextafter(x, math.inf)


def down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def exactly(message: str) -> str:
    return f"^{re.escape(message)}$"


# ------------------------------------------------------------------ config
@pytest.mark.parametrize(
    ("cls", "name", "ok", "bad", "allowed"),
    [
        (WorldConfig, "velocity_retention", [0.0, 1.0], [down(0.0), up(1.0)], "a finite number in [0, 1]"),
        (WorldConfig, "push_velocity_factor", [0.0, 1.0], [down(0.0), up(1.0)], "a finite number in [0, 1]"),
        (WorldConfig, "wall_bounce", [-1.0, 0.0], [down(-1.0), up(0.0)], "a finite number in [-1, 0]"),
        (WorldConfig, "body_radius", [0.0], [down(0.0)], "a finite number >= 0"),
        (WorldConfig, "accel_gain", [0.0], [down(0.0)], "a finite number >= 0"),
        (WorldConfig, "sense_radius", [up(0.0)], [0.0], "a finite number > 0"),
        (WorldConfig, "max_speed", [up(0.0)], [0.0], "a finite number > 0"),
        (WorldConfig, "arena_size", [40.0], [0.0], "a finite number > 0"),
        (WorldConfig, "max_cycles", [1], [0], "an integer >= 1"),
        (WorldConfig, "k_max", [0], [-1], "an integer >= 0"),
        (WorldConfig, "exclusion_sweeps", [0], [-1], "an integer >= 0"),
        (WorldConfig, "start_margin", [0.0, down(10.0)], [10.0, down(0.0)], "a number in [0, arena_size/2 = 10.0)"),
        (TrackingConfig, "clip_high", [100.0], [up(100.0)], "a finite number in [0, 100]"),
        (TrackingConfig, "clip_low", [0.0], [down(0.0)], "a finite number in [0, 100]"),
        (TrackingConfig, "center_low", [65.0], [up(65.0)], "at most center_high=65.0"),
        (TrackingConfig, "amplitude_low", [16.0], [up(16.0)], "at most amplitude_high=16.0"),
        (CoverageConfig, "jitter", [0.0, 26.0], [down(0.0), up(26.0)], "a finite number in [0, 26]"),
        (CoverageConfig, "grid_low", [down(86.0)], [86.0], "below grid_high=86.0"),
        (CoverageConfig, "lloyd_lattice", [2, 4096], [1, 4097], "an integer in [2, 4096]"),
        (MultiGoalConfig, "jitter", [33.0], [up(33.0)], "a finite number in [0, 33]"),
        (MultiGoalConfig, "n_goals", [1, 4], [0, 5], "an integer in [1, 4]"),
    ],
)
def test_config_bounds_on_the_line_and_one_step_outside(
    cls: type[WorldConfig], name: str, ok: list[Any], bad: list[Any], allowed: str
) -> None:
    small = {"arena_size": 20.0, "n_agents": 2, "body_radius": 0.0} if name == "start_margin" else {}
    for value in ok:
        assert getattr(cls(**small, **{name: value}), name) == value
    for value in bad:
        with pytest.raises(ValueError, match=exactly(f"{name}={value!r} is invalid: expected {allowed}")):
            cls(**small, **{name: value})


def test_the_start_packing_limit_is_inclusive() -> None:
    """293 bodies of radius 2 fit the default arena's start square (fraction 0.3995 ≤ 0.40); 294 do not."""
    assert TrackingConfig(n_agents=293).n_agents == 293
    message = (
        "n_agents=294 is invalid: expected at most 293 agents for arena_size=100.0 and body_radius=2.0 "
        "(start packing fraction 0.40 > 0.4); raise arena_size to keep the density"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        TrackingConfig(n_agents=294)


def test_a_packing_fraction_of_exactly_the_limit_is_accepted() -> None:
    """100 bodies whose radius makes the start packing fraction exactly 0.40 (to the last bit) are
    accepted; one body more, or the next float of radius, is refused."""
    side = 96.0
    radius = math.sqrt(MAX_START_PACKING * side**2 / (100 * math.pi))
    assert 100 * math.pi * radius**2 / side**2 == MAX_START_PACKING
    assert TrackingConfig(n_agents=100, body_radius=radius).n_agents == 100
    for changes in ({"n_agents": 101, "body_radius": radius}, {"n_agents": 100, "body_radius": up(radius)}):
        with pytest.raises(ValueError, match=re.escape(f"n_agents={changes['n_agents']} is invalid: expected at most")):
            TrackingConfig(**changes)


def test_a_memory_estimate_of_exactly_the_limit_is_accepted() -> None:
    """A Coverage config whose estimate is exactly ``MAX_ENV_BYTES`` is built; one agent more is refused."""
    cfg = {"body_radius": 0.0, "k_max": 0, "lloyd_lattice": 41}
    per_agent = (
        CoverageConfig(n_agents=2, **cfg).estimated_bytes() - CoverageConfig(n_agents=1, **cfg).estimated_bytes()
    )
    fixed = CoverageConfig(n_agents=1, **cfg).estimated_bytes() - per_agent
    n = (MAX_ENV_BYTES - fixed) // per_agent
    assert n * per_agent + fixed == MAX_ENV_BYTES  # this lattice makes the limit reachable exactly
    assert CoverageConfig(n_agents=n, **cfg).estimated_bytes() == MAX_ENV_BYTES
    with pytest.raises(ValueError, match=re.escape(f"n_agents={n + 1} is invalid: expected at most {n:,} agents")):
        CoverageConfig(n_agents=n + 1, **cfg)


def test_the_memory_limit_is_inclusive() -> None:
    """The largest swarm the estimate allows is built; one agent more is refused before allocation."""
    per_agent = WorldConfig(body_radius=0.0)._bytes_per_agent()
    most = MAX_ENV_BYTES // per_agent
    assert WorldConfig(n_agents=most, body_radius=0.0).estimated_bytes() <= MAX_ENV_BYTES
    message = (
        f"n_agents={most + 1} is invalid: expected at most {most:,} agents with k_max=8; this config would need "
        f"about 8.0 GiB for one env (limit MAX_ENV_BYTES = 8 GiB)"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        WorldConfig(n_agents=most + 1, body_radius=0.0)


# ------------------------------------------------------------ reset options
def _line(n: int = 10, gap: float = 8.0) -> np.ndarray:
    return np.column_stack([10.0 + gap * np.arange(n), np.full(n, 50.0)])


@pytest.mark.parametrize("gap", [4.0, 4.0 - 0.5e-6, down(4.0)], ids=["2r", "within-tolerance", "ulp-below"])
def test_bodies_exactly_two_radii_apart_are_a_valid_start(gap: float) -> None:
    """Centre distance ``2r`` (and anything within the 1e−6 tolerance below it) is not an overlap."""
    start = _line()
    start[3] = start[2] + [gap, 0.0]
    env = spin_envs.make("tracking").unwrapped
    env.reset(seed=0, options={"positions": start})
    np.testing.assert_array_equal(env.positions, start)


def test_bodies_exactly_at_the_tolerance_are_a_valid_start_and_one_step_closer_are_not() -> None:
    """The overlap threshold itself, ``2r − 1e−6``, is accepted; one float step closer is refused."""
    threshold = 4.0 - 1e-6
    start = _line()
    start[0], start[1] = [0.0, 50.0], [threshold, 50.0]  # from the wall, so the gap is exactly the threshold
    env = spin_envs.make("tracking").unwrapped
    env.reset(seed=0, options={"positions": start})
    np.testing.assert_array_equal(env.positions, start)
    start[1] = [down(threshold), 50.0]
    with pytest.raises(ValueError, match=re.escape("overlapping bodies: agent_0 and agent_1 are 3.999999 apart")):
        env.reset(seed=0, options={"positions": start})


def test_bodies_closer_than_the_tolerance_are_refused_with_the_pair() -> None:
    start = _line()
    start[3] = start[2] + [4.0 - 2e-6, 0.0]
    message = (
        "options['positions'] has overlapping bodies: agent_2 and agent_3 are 3.999998 apart, "
        "expected at least 2·body_radius = 4.0"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make("tracking").reset(seed=0, options={"positions": start})
    start[7] = start[6] + [3.0, 0.0]  # a second pair: the lowest pair is named
    with pytest.raises(ValueError, match=re.escape("agent_2 and agent_3")):
        spin_envs.make("tracking").reset(seed=0, options={"positions": start})


@pytest.mark.parametrize("key", ["positions", "targets"])
def test_points_on_the_arena_walls_are_inside(key: str) -> None:
    env = spin_envs.make("multi_goal").unwrapped
    if key == "positions":
        start = _line()
        start[0], start[9] = [0.0, 0.0], [100.0, 100.0]
        env.reset(seed=0, options={"positions": start})
        np.testing.assert_array_equal(env.positions, start)
    else:
        goals = [[100.0, 0.0], [0.0, 100.0], [0.0, 0.0]]
        env.reset(seed=0, options={"targets": goals})
        np.testing.assert_array_equal(env.targets, goals)


@pytest.mark.parametrize("key", ["positions", "targets", "target_path"])
@pytest.mark.parametrize("value", [down(0.0), up(100.0)], ids=["below-0", "above-L"])
def test_points_one_step_outside_the_arena_are_refused(key: str, value: float) -> None:
    start = {"positions": _line(), "targets": np.full((1, 2), 50.0), "target_path": np.full((121, 1, 2), 50.0)}[key]
    start.reshape(-1)[-1] = value
    message = f"options[{key!r}] has points outside the arena [0, 100.0]²"
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make("tracking").reset(seed=0, options={key: start})


def test_a_speed_exactly_at_max_speed_is_a_valid_start() -> None:
    env = spin_envs.make("tracking").unwrapped
    velocities = np.zeros((10, 2))
    velocities[4] = [2.6, 0.0]
    env.reset(seed=0, options={"velocities": velocities})
    np.testing.assert_array_equal(env.velocities, velocities)
    velocities[4] = [2.6 * 1.001, 0.0]
    message = "options['velocities'] has agent_4 at speed 2.6026: expected at most max_speed = 2.6"
    with pytest.raises(ValueError, match=exactly(message)):
        env.reset(seed=0, options={"velocities": velocities})


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"positions": np.zeros((9, 2))}, "options['positions'] has shape (9, 2): expected (10, 2)"),
        ({"positions": np.full((10, 2), np.nan)}, "options['positions'] contains NaN or inf"),
        ({"targets": np.zeros((2, 2))}, "options['targets'] has shape (2, 2): expected (1, 2)"),
        (
            {"target_path": np.full((120, 1, 2), 50.0)},
            "options['target_path'] has shape (120, 1, 2): expected (121, 1, 2)",
        ),
        (
            {"targets": [[50.0, 50.0]], "target_path": np.full((121, 1, 2), 50.0)},
            "options has both 'targets' and 'target_path': give one (the path's first row is the start)",
        ),
    ],
)
def test_bad_reset_options_exact_messages(options: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make("tracking").reset(seed=0, options=options)


def test_a_target_path_follows_a_changed_horizon() -> None:
    """The path length is ``max_cycles + 1`` of the env's current horizon."""
    env = spin_envs.make("tracking").unwrapped
    env.max_cycles = 3
    env.reset(seed=0, options={"target_path": np.full((4, 1, 2), 50.0)})
    with pytest.raises(ValueError, match=re.escape("expected (4, 1, 2)")):
        env.reset(seed=0, options={"target_path": np.full((121, 1, 2), 50.0)})


# ------------------------------------------------------------------ actions
@pytest.mark.parametrize("value", [0.0, 1.0])
def test_strict_actions_accept_the_ends_of_the_range(value: float) -> None:
    env = spin_envs.make("tracking", strict_actions=True).unwrapped
    env.reset_arrays(seed=0)
    env.step_arrays(np.full((10, 5), value))


@pytest.mark.parametrize("value", [down(0.0), up(1.0)])
def test_strict_actions_refuse_one_step_outside(value: float) -> None:
    env = spin_envs.make("tracking", strict_actions=True).unwrapped
    env.reset_arrays(seed=0)
    actions = np.full((10, 5), 0.5)
    actions[5, 2] = value
    message = f"action of agent_5 is {actions[5].tolist()}: expected values in [0, 1] (strict_actions=True)"
    with pytest.raises(ValueError, match=exactly(message)):
        env.step_arrays(actions)


def test_lenient_actions_are_clipped_onto_the_range() -> None:
    """Without ``strict_actions`` an action just outside acts as the range end."""
    a = spin_envs.make("tracking").unwrapped
    b = spin_envs.make("tracking").unwrapped
    a.reset_arrays(seed=2)
    b.reset_arrays(seed=2)
    over = np.full((10, 5), 0.5)
    over[:, 2], over[:, 1] = up(1.0) * 3, -2.0
    ends = np.full((10, 5), 0.5)
    ends[:, 2], ends[:, 1] = 1.0, 0.0
    np.testing.assert_array_equal(a.step_arrays(over)[0], b.step_arrays(ends)[0])


def test_non_finite_actions_name_the_agent_exactly() -> None:
    env = spin_envs.make("tracking").unwrapped
    env.reset_arrays(seed=0)
    actions = np.zeros((10, 5))
    actions[7, 0] = np.inf
    message = "action of agent_7 contains NaN or inf: expected finite values in [0, 1]"
    with pytest.raises(ValueError, match=exactly(message)):
        env.step_arrays(actions)


# ------------------------------------------------------------------- stress
def test_stress_levels_at_the_ends_of_their_ranges() -> None:
    assert stress_layers(0.0, 0.0) == ()
    assert [s.kind for s in stress_layers(1e-300, 1.0)] == ["noise", "dropout"]
    spin_envs.make("tracking", dropout_rate=1.0)
    GaussianObservationNoise(spin_envs.make("tracking"), 0.0)
    CoordinateDropout(spin_envs.make("tracking"), 0.0)
    CoordinateDropout(spin_envs.make("tracking"), 1.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise_sigma": down(0.0)}, f"noise_sigma={down(0.0)!r} is invalid: expected a number >= 0"),
        ({"noise_sigma": math.inf}, "noise_sigma=inf is invalid: expected a finite number >= 0"),
        ({"noise_sigma": True}, "noise_sigma=True is invalid: expected a finite number >= 0"),
        ({"dropout_rate": down(0.0)}, f"dropout_rate={down(0.0)!r} is invalid: expected a number >= 0"),
        ({"dropout_rate": up(1.0)}, f"dropout_rate={up(1.0)!r} is invalid: expected a rate in [0, 1]"),
        ({"dropout_rate": math.nan}, "dropout_rate=nan is invalid: expected a finite number >= 0"),
    ],
)
def test_stress_options_refused_one_step_outside(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make("tracking", **kwargs)
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make_vec("tracking", num_envs=2, **kwargs)


def test_wrapper_levels_refused_one_step_outside() -> None:
    env = spin_envs.make("tracking")
    with pytest.raises(ValueError, match=exactly(f"sigma={down(0.0)!r} is invalid: expected a finite number >= 0")):
        GaussianObservationNoise(env, down(0.0))
    with pytest.raises(ValueError, match=exactly(f"rate={up(1.0)!r} is invalid: expected a number in [0, 1]")):
        CoordinateDropout(env, up(1.0))
    with pytest.raises(ValueError, match=exactly(f"rate={down(0.0)!r} is invalid: expected a number in [0, 1]")):
        CoordinateDropout(env, down(0.0))


# ------------------------------------------------------------------- vector
def test_vector_env_arguments_exact_messages() -> None:
    assert spin_envs.make_vec("tracking", num_envs=1).num_envs == 1
    for bad in (0, True, 2.0):
        with pytest.raises(ValueError, match=exactly(f"num_envs={bad!r} is invalid: expected an integer >= 1")):
            spin_envs.make_vec("tracking", num_envs=bad)
    vec = spin_envs.make_vec("tracking", num_envs=2)
    with pytest.raises(TypeError, match=exactly("seed=True is invalid: expected an int, one seed per copy, or None")):
        vec.reset(seed=True)
    with pytest.raises(ValueError, match=exactly("seed has 1 entries: expected one per copy (2)")):
        vec.reset(seed=[1])
    with pytest.raises(ValueError, match=re.escape("options['reset_mask'] must be a bool array of shape (2,), got")):
        vec.reset(seed=0, options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match=re.escape("options['reset_mask'] must be a bool array of shape (2,), got")):
        vec.reset(seed=0, options={"reset_mask": np.array([True])})
    message = "autoreset_mode='sometimes' is invalid: expected one of ['next_step', 'same_step']"
    with pytest.raises(ValueError, match=exactly(message)):
        spin_envs.make_vec("tracking", num_envs=2, autoreset_mode="sometimes")


def test_max_cycles_setter_refuses_exactly() -> None:
    env = spin_envs.make("tracking")
    env.unwrapped.max_cycles = 1
    for bad in (0, True):
        with pytest.raises(ValueError, match=exactly(f"max_cycles={bad!r} is invalid: expected an integer >= 1")):
            env.unwrapped.max_cycles = bad


def test_a_one_step_horizon_truncates_after_the_first_step() -> None:
    """``max_cycles = 1``: the first step truncates, the step after it is refused until a reset."""
    env = spin_envs.make("tracking", max_cycles=1).unwrapped
    env.reset_arrays(seed=0)
    assert env.step_arrays(np.zeros((10, 5)))[2] is True
    with pytest.raises(RuntimeError, match=re.escape("call reset() first")):
        env.step_arrays(np.zeros((10, 5)))
    env2 = spin_envs.make("tracking", max_cycles=2).unwrapped
    env2.reset_arrays(seed=0)
    assert env2.step_arrays(np.zeros((10, 5)))[2] is False
    assert env2.step_arrays(np.zeros((10, 5)))[2] is True


@pytest.mark.parametrize("how", ["single", "vector"])
def test_the_unknown_reset_option_warning_names_the_callers_line(how: str) -> None:
    env = spin_envs.make("tracking") if how == "single" else spin_envs.make_vec("tracking", num_envs=2)
    with pytest.warns(UserWarning, match=r"^ignoring unknown reset option\(s\) \['bogus'\]: expected one of ") as got:
        env.reset(seed=0, options={"bogus": 1})
    assert [w.filename for w in got] == [__file__]


@pytest.mark.parametrize("value", [np.zeros((10, 2)), 1.0, np.zeros((3, 10, 2))])
def test_a_vector_reset_option_without_one_entry_per_copy_is_refused(value: Any) -> None:
    env = spin_envs.make_vec("tracking", num_envs=2)
    shape = np.asarray(value).shape
    message = f"options['positions'] has shape {shape}: expected a leading axis of 2 copies"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        env.reset(seed=0, options={"positions": value})
