"""The actor's centroid feature: a plain loop reference, shapes, and its use end to end."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import spin_envs
from mappo_training.checkpoint import load_checkpoint
from mappo_training.config import TrainConfig
from mappo_training.networks import CentroidFeature, actor_net, env_info_of, feature_lattice
from mappo_training.policy import MappoPolicy
from mappo_training.trainer import train

from .conftest import tiny_config


def _loop_centroids(pos: np.ndarray, arena: float, lattice: int) -> np.ndarray:
    """Voronoi centroids by a double loop over lattice points and agents (ties to the lower index)."""
    n = len(pos)
    sums, mass = np.zeros((n, 2)), np.zeros(n)
    for gx in range(lattice):
        for gy in range(lattice):
            q = np.array([(gx + 0.5) * arena / lattice, (gy + 0.5) * arena / lattice])
            best, owner = np.inf, -1
            for i in range(n):
                d = float(np.sum((q - pos[i]) ** 2))
                if d < best:
                    best, owner = d, i
            sums[owner] += q
            mass[owner] += 1
    return np.where(mass[:, None] > 0, sums / np.maximum(mass, 1)[:, None], pos)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(1, 9))
def test_centroid_feature_matches_a_plain_loop(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 60, size=(n, 2)).astype(np.float32)
    obs = np.concatenate([pos, rng.normal(size=(n, 3)).astype(np.float32)], axis=1)
    out = CentroidFeature(60.0, 12)(torch.from_numpy(obs)).numpy()
    assert out.shape == (n, 5 + 2)
    np.testing.assert_array_equal(out[:, :5], obs)
    np.testing.assert_allclose(out[:, 5:], _loop_centroids(pos.astype(np.float64), 60.0, 12) - pos, atol=1e-4)


def test_centroid_feature_batches_and_empty_cells() -> None:
    feature = CentroidFeature(100.0, 32)
    rng = np.random.default_rng(0)
    obs = torch.from_numpy(rng.uniform(0, 100, size=(3, 4, 10, 6)).astype(np.float32))
    out = feature(obs)
    assert out.shape == (3, 4, 10, 8)
    torch.testing.assert_close(out[1, 2], feature(obs[1, 2]))
    # Two agents on the same spot: the first takes the cell, the second's empty cell gives 0.
    twin = torch.tensor([[50.0, 50.0], [50.0, 50.0], [10.0, 10.0]])
    assert torch.equal(feature(twin)[1, 2:], torch.zeros(2))
    assert feature_lattice(10) == 32 and feature_lattice(100) == 80


def test_actor_with_features_takes_raw_observations() -> None:
    info = env_info_of(spin_envs.make("coverage"))
    net = actor_net(info, 16, 1, 0.5, features="centroid")
    loc, scale = net(torch.rand(7, 10, info["obs_dim"]) * 100)
    assert loc.shape == scale.shape == (7, 10, 5)
    assert not any("points" in key for key in net.state_dict())
    with pytest.raises(ValueError, match="features='voronoi'"):
        actor_net(info, 16, 1, 0.5, features="voronoi")
    with pytest.raises(ValueError, match="actor_features"):
        TrainConfig(actor_features="voronoi")


@pytest.mark.slow
def test_feature_run_trains_and_loads_as_a_policy(tmp_path) -> None:
    cfg = tiny_config("coverage", iterations=1, actor_features="centroid", zero_init_mean=True)
    summary = train(cfg, tmp_path, progress=False)
    assert np.isfinite(summary["eval"]["lloyd_final_mean"])
    payload = load_checkpoint(tmp_path / "checkpoint.pt")
    assert payload["config"]["actor_features"] == "centroid"
    env = spin_envs.make("coverage")
    policy = MappoPolicy.from_checkpoint(tmp_path / "checkpoint.pt", env)
    obs, _ = env.reset(seed=100)
    actions = policy.act(obs)
    assert all(env.action_space(a).contains(v) for a, v in actions.items())
    # Old checkpoints without the field load with the default (no extra inputs).
    assert (
        TrainConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "actor_features"}).actor_features
        == "none"
    )
