"""The MAPPO actor in plain torch: what a trained policy needs to act, without TorchRL.

``obs (…, N, obs_dim) → [feature] → FixedScale → SharedMLP → GaussianHead → (loc, scale)``,
each ``(…, N, 5)``: one MLP shared by every agent (the same parameters, any ``N``), then the
parameters of a ``TanhNormal`` with ``low=0, high=1`` over the action box ``[hold, left,
right, down, up]``, whose deterministic action is ``(tanh(loc) + 1) / 2``.

The trainer wraps this very network in TorchRL's ``ProbabilisticActor``
(:func:`mappo_training.networks.make_actor`); the layers and their names are those of TorchRL's
``MultiAgentMLP(share_params=True, centralized=False)`` and of TensorDict's
``NormalParamExtractor("biased_softplus_<initial_scale>")``, built in the same order from the
same random stream, so a checkpoint's ``"actor"`` state dict (``"1.params.0.weight"``, …) is
the same whichever of them wrote it, and loading a policy imports torch only.

With ``features="centroid"`` (``TrainConfig.actor_features``) the actor first appends to
every agent's observation the vector from it to the centroid of its Voronoi cell
(:class:`CentroidFeature`), computed from the agents' broadcast positions, the same shared
state the Lloyd controller reads: the descent direction of the coverage cost, which the
shared MLP cannot derive from its own local observation.

Observations are raw arena units (positions up to 100), so the network starts with a fixed,
non-learned affine scaling (:class:`FixedScale`) that maps every feature to roughly unit
range; the scale depends only on the env config, so a checkpoint needs no running statistics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from mappo_training.config import ACTOR_FEATURES
from spin_envs.core import observation_layout

__all__ = [
    "CentroidFeature",
    "FixedScale",
    "GaussianHead",
    "NearestFirstTargets",
    "SharedMLP",
    "actor_net",
    "deterministic_action",
    "env_info_of",
    "feature_lattice",
    "observation_scaling",
    "zero_loc_outputs",
]

#: The smallest scale the head returns (TensorDict's ``NormalParamExtractor`` default).
SCALE_FLOOR = 1e-4
#: The value the biased softplus adds to its output, so that it never returns less.
SOFTPLUS_MIN = 0.01


class FixedScale(nn.Module):
    """``y = (x − offset) / scale`` with constant buffers of shape ``(features,)``."""

    # Buffers, declared so that type checkers see tensors (nn.Module.__getattr__ is untyped).
    offset: torch.Tensor
    scale: torch.Tensor

    def __init__(self, offset: np.ndarray, scale: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("offset", torch.as_tensor(offset, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.offset) / self.scale


class CentroidFeature(nn.Module):
    """Append ``c_i − x_i`` to every agent's observation: ``(…, N, obs_dim) → (…, N, obs_dim + 2)``.

    ``x_i`` is agent ``i``'s own position (observation slots 0–1) and ``c_i`` the centroid of
    its Voronoi cell clipped to the arena, sampled on the centres of a ``lattice × lattice``
    grid (each point goes to its nearest agent, ties to the lower index); an agent whose cell
    holds no point gets 0. Vectorised over every leading dimension, so it runs inside the
    actor on collection steps and PPO minibatches alike.
    """

    points: torch.Tensor  # (Q, 2) buffer, declared for type checkers

    def __init__(self, arena_size: float, lattice: int) -> None:
        super().__init__()
        axis = (torch.arange(lattice, dtype=torch.float32) + 0.5) * (arena_size / lattice)
        points = torch.stack(torch.meshgrid(axis, axis, indexing="ij"), dim=-1).reshape(-1, 2)
        # Derived from the config, so not part of the checkpoint's state dict.
        self.register_buffer("points", points, persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs[..., 0:2]  # (…, N, 2)
        d2 = (self.points.unsqueeze(-2) - x.unsqueeze(-3)).square().sum(-1)  # (…, Q, N)
        owner = nn.functional.one_hot(d2.argmin(-1), x.shape[-2]).to(obs.dtype)  # (…, Q, N)
        mass = owner.sum(-2).unsqueeze(-1)  # (…, N, 1)
        centroid = owner.transpose(-1, -2) @ self.points / mass.clamp(min=1.0)
        return torch.cat([obs, torch.where(mass > 0, centroid - x, torch.zeros_like(x))], dim=-1)


class NearestFirstTargets(nn.Module):
    """Reorder every agent's target slots nearest first: ``(…, N, obs_dim) → (…, N, obs_dim)``.

    The env lists the ``M`` relative targets in target order, so a shared actor must learn an
    argmin over ``M`` vectors to head for the nearest one; sorted (stable, ties to the lower
    index) the nearest is always slot 0 and the rest follow by distance. Nothing is added: the
    input is a permutation of the agent's own observation.
    """

    def __init__(self, n_targets: int, k_max: int) -> None:
        super().__init__()
        lay = observation_layout(n_targets, k_max)["targets"]
        self.start, self.n_targets = lay.start, n_targets

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        lo, hi = self.start, self.start + 2 * self.n_targets
        targets = obs[..., lo:hi].unflatten(-1, (self.n_targets, 2))  # (…, N, M, 2)
        order = torch.argsort(targets.square().sum(-1), dim=-1, stable=True)  # (…, N, M)
        ranked = torch.gather(targets, -2, order.unsqueeze(-1).expand_as(targets)).flatten(-2)
        return torch.cat([obs[..., :lo], ranked, obs[..., hi:]], dim=-1)


def feature_lattice(n_agents: int) -> int:
    """Grid points per axis for :class:`CentroidFeature`: 32, or ``⌈8√N⌉`` (~64 per cell) if more."""
    return max(32, math.ceil(8 * math.sqrt(n_agents)))


def observation_scaling(env_info: dict[str, Any], features: str = "none") -> tuple[np.ndarray, np.ndarray]:
    """Offset and scale ``(obs_dim + ACTOR_FEATURES[features],)`` for one agent's (augmented) observation.

    Own position → ``[−1, 1]``; velocity / ``max_speed``; relative targets / ``L/4``;
    relative peers / ``sense_radius``; the peer mask unchanged; the centroid offset / ``sense_radius``.
    """
    half = env_info["arena_size"] / 2.0
    lay = observation_layout(env_info["n_targets"], env_info["k_max"])
    offset = np.zeros(env_info["obs_dim"])
    scale = np.ones(env_info["obs_dim"])
    offset[lay["position"]], scale[lay["position"]] = half, half
    scale[lay["velocity"]] = env_info["max_speed"]
    scale[lay["targets"]] = env_info["arena_size"] / 4.0
    scale[lay["peers"]] = env_info["sense_radius"]
    extra = ACTOR_FEATURES[features]
    return np.concatenate([offset, np.zeros(extra)]), np.concatenate([scale, np.full(extra, env_info["sense_radius"])])


class SharedMLP(nn.Module):
    """One MLP applied to every agent's input: ``(…, N, in) → (…, N, out)``, for any ``N``.

    ``params`` is ``Linear, Tanh, …, Linear`` (``depth`` hidden layers of ``cells``), the
    layers of TorchRL's ``MLP`` in its order, so that its state dict keys are
    ``params.<layer>.weight`` as in a shared-parameter ``MultiAgentMLP``.
    """

    def __init__(self, in_features: int, out_features: int, depth: int, cells: int) -> None:
        super().__init__()
        sizes = [in_features, *[cells] * depth]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [nn.Linear(a, b), nn.Tanh()]
        self.params = nn.Sequential(*layers, nn.Linear(sizes[-1], out_features))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.params(x)


class GaussianHead(nn.Module):
    """``(…, 2k) → (loc (…, k), scale (…, k))``: ``scale = softplus(x + b) + 0.01``, at least 1e-4.

    ``b`` is chosen so that a zero input gives ``initial_scale`` (computed in float32, as
    TensorDict's ``biased_softplus`` does).
    """

    def __init__(self, initial_scale: float) -> None:
        super().__init__()
        shifted = torch.tensor(initial_scale - SOFTPLUS_MIN)
        self.bias = float(shifted.expm1().clamp_min(1e-6).log().item())

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw = x.chunk(2, -1)
        scale = (nn.functional.softplus(raw + self.bias) + SOFTPLUS_MIN).clamp_min(SCALE_FLOOR)
        return loc, scale


def actor_net(
    env_info: dict[str, Any],
    cells: int,
    depth: int,
    initial_scale: float,
    n_agents: int | None = None,
    features: str = "none",
) -> nn.Sequential:
    """``obs (…, N, obs_dim) → (loc, scale)``; ``n_agents`` may differ from training (shared parameters).

    ``features``: a key of :data:`ACTOR_FEATURES`; ``"centroid"`` puts a :class:`CentroidFeature` first,
    ``"nearest_first"`` a :class:`NearestFirstTargets`.
    """
    if features not in ACTOR_FEATURES:
        raise ValueError(f"features={features!r} is invalid: expected one of {list(ACTOR_FEATURES)}")
    n = env_info["n_agents"] if n_agents is None else n_agents
    front: list[nn.Module] = []
    if features == "centroid":
        front.append(CentroidFeature(env_info["arena_size"], feature_lattice(n)))
    elif features == "nearest_first":
        front.append(NearestFirstTargets(env_info["n_targets"], env_info["k_max"]))
    return nn.Sequential(
        *front,
        FixedScale(*observation_scaling(env_info, features)),
        SharedMLP(env_info["obs_dim"] + ACTOR_FEATURES[features], 2 * 5, depth, cells),
        GaussianHead(initial_scale),
    )


def zero_loc_outputs(net: nn.Sequential) -> None:
    """Zero the last layer's weights and biases for the 5 ``loc`` outputs: mean action 0.5, no drift."""
    last = next(m for m in net if isinstance(m, SharedMLP)).params[-1]
    assert isinstance(last, nn.Linear)
    with torch.no_grad():
        last.weight[:5].zero_()
        last.bias[:5].zero_()


def deterministic_action(net: nn.Module, obs: torch.Tensor) -> torch.Tensor:
    """Mean action ``(…, N, 5)`` in ``[0, 1]``: the TanhNormal's deterministic sample ``(tanh(loc) + 1) / 2``."""
    loc, _ = net(obs)
    return (torch.tanh(loc) + 1.0) / 2.0


def env_info_of(env: Any) -> dict[str, Any]:
    """The sizes and scales the networks need, from a ``SwarmEnv`` (or a batched env's first copy)."""
    cfg = env.config
    return {
        "scenario": env.scenario_name,
        "n_agents": cfg.n_agents,
        "n_targets": env.n_targets,
        "k_max": cfg.k_max,
        "obs_dim": env.obs_dim,
        "arena_size": float(cfg.arena_size),
        "max_speed": float(cfg.max_speed),
        "sense_radius": float(cfg.sense_radius),
    }
