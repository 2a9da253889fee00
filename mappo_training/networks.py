"""Actor and critic: a shared-parameter ``MultiAgentMLP`` actor and a centralised critic on ``state()``.

Observations and states are raw arena units (positions up to 100), so both networks
start with a fixed, non-learned affine scaling (:class:`FixedScale`) that maps every
feature to roughly unit range; the scale depends only on the env config, so a
checkpoint needs no running statistics.

Actor: ``obs (…, N, obs_dim) → FixedScale → MultiAgentMLP(centralized=False,
share_params=True) → (loc, scale) (…, N, 5)``, a ``TanhNormal`` with ``low=0, high=1``
over the action box ``[hold, left, right, down, up]``; its deterministic action is
``(tanh(loc) + 1) / 2``.

With ``features="centroid"`` (``TrainConfig.actor_features``) the actor first appends to
every agent's observation the vector from it to the centroid of its Voronoi cell
(:class:`CentroidFeature`), computed from the agents' broadcast positions, the same shared
state the Lloyd controller reads: the descent direction of the coverage cost, which the
shared MLP cannot derive from its own local observation.

Critic (:class:`CriticNet`): centralised on ``state()``, and independent of ``N``: each
agent's position, velocity and offsets to every target are embedded by one shared layer,
and the team enters the value MLP as the mean and max of those embeddings over agents
(with the targets and ``t/T``), so one critic trains at one ``N`` and runs at another.
Without agent credit it returns one team value broadcast to every agent ``(…, N, 1)`` (as
in the paper's MAPPO baseline; docs/mappo.md); with ``per_agent=True`` (agent credit, see
``TrainConfig.agent_credit``) the MLP also takes the agent's own embedding and scaled
observation and returns one value per agent.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal

from mappo_training.config import ACTOR_FEATURES
from spin_envs.core import observation_layout

OBS_KEY = ("agents", "observation")
ACTION_KEY = ("agents", "action")
LOG_PROB_KEY = ("agents", "action_log_prob")
VALUE_KEY = ("agents", "state_value")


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


class CriticNet(nn.Module):
    """``state (…, S)`` (+ own observations ``(…, N, obs_dim)``) ``→ V (…, N, 1)``, for any ``N``.

    ``state`` layout (``SwarmEnv.state``): positions ``2N``, velocities ``2N``, targets
    ``2M``, ``t / T``; ``N`` is read from its length, so the parameters do not depend on it.
    Every agent becomes a token ``[position, velocity, every target relative to it]``
    ``(…, N, 4 + 2M)`` (scaled), embedded by a shared layer ``(…, N, pool_cells)``; the team is
    summarised by the mean and the max of the embeddings over agents (permutation-invariant and
    of fixed size at every ``N``). The value MLP reads ``[mean, max, scaled targets, t/T]``, plus,
    with ``per_agent=True``, the agent's own embedding and scaled observation, one value per agent;
    without it one team value, broadcast to every agent.
    """

    def __init__(
        self, env_info: dict[str, Any], cells: int, depth: int, per_agent: bool = False, pool_cells: int = 64
    ) -> None:
        super().__init__()
        self.per_agent = per_agent
        m, size = env_info["n_targets"], env_info["arena_size"]
        self.n_targets = m
        self.centre = size / 2.0
        self.max_speed = float(env_info["max_speed"])
        self.rel_scale = size / 4.0
        self.embed = nn.Sequential(nn.Linear(4 + 2 * m, pool_cells), nn.Tanh())
        own = env_info["obs_dim"] + pool_cells if per_agent else 0
        self.scale_obs = FixedScale(*observation_scaling(env_info)) if per_agent else None
        self.mlp = MLP(
            in_features=2 * pool_cells + 2 * m + 1 + own,
            out_features=1,
            depth=depth,
            num_cells=cells,
            activation_class=nn.Tanh,
        )

    def n_agents_of(self, state: torch.Tensor) -> int:
        """``N`` from the state's length ``4N + 2M + 1``."""
        n, rest = divmod(state.shape[-1] - 2 * self.n_targets - 1, 4)
        if rest or n < 1:
            raise ValueError(
                f"state of size {state.shape[-1]} is invalid: expected 4N + 2M + 1 with M={self.n_targets}, N >= 1"
            )
        return n

    def forward(self, state: torch.Tensor, obs: torch.Tensor | None = None) -> torch.Tensor:
        n, m = self.n_agents_of(state), self.n_targets
        pos = state[..., : 2 * n].unflatten(-1, (n, 2))  # (…, N, 2)
        vel = state[..., 2 * n : 4 * n].unflatten(-1, (n, 2))
        tgt = state[..., 4 * n : 4 * n + 2 * m].unflatten(-1, (m, 2))  # (…, M, 2)
        rel = (tgt.unsqueeze(-3) - pos.unsqueeze(-2)).flatten(-2) / self.rel_scale  # (…, N, 2M)
        tokens = torch.cat([(pos - self.centre) / self.centre, vel / self.max_speed, rel], dim=-1)
        emb = self.embed(tokens)  # (…, N, pool_cells)
        team = torch.cat(
            [emb.mean(-2), emb.amax(-2), ((tgt - self.centre) / self.centre).flatten(-2), state[..., -1:]], dim=-1
        )
        if self.scale_obs is None:
            value = self.mlp(team)
            return value.unsqueeze(-2).expand(*value.shape[:-1], n, 1)
        if obs is None:
            raise ValueError("obs=None is invalid for a per-agent critic: expected observations (…, N, obs_dim)")
        team = team.unsqueeze(-2).expand(*team.shape[:-1], n, team.shape[-1])
        return self.mlp(torch.cat([team, emb, self.scale_obs(obs)], dim=-1))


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
        MultiAgentMLP(
            n_agent_inputs=env_info["obs_dim"] + ACTOR_FEATURES[features],
            n_agent_outputs=2 * 5,
            n_agents=n,
            centralized=False,
            share_params=True,
            depth=depth,
            num_cells=cells,
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(scale_mapping=f"biased_softplus_{initial_scale}"),
    )


def zero_loc_outputs(net: nn.Sequential) -> None:
    """Zero the last layer's weights and biases for the 5 ``loc`` outputs: mean action 0.5, no drift."""
    # MultiAgentMLP keeps its weights in a TensorDict ("params.<layer>.weight"); the output layer is last.
    mlp = next(m for m in net if isinstance(m, MultiAgentMLP))
    params = dict(mlp.named_parameters())
    layer = max(int(name.split(".")[-2]) for name in params if name.endswith("weight"))
    with torch.no_grad():
        for kind in ("weight", "bias"):
            key = next(name for name in params if name.endswith(f"{layer}.{kind}"))
            params[key][:5].zero_()


def make_actor(net: nn.Module) -> ProbabilisticActor:
    """Wrap the actor net as a TorchRL probabilistic actor (log-prob under ``("agents", "action_log_prob")``)."""
    module = TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[("agents", "loc"), ("agents", "scale")])
    return ProbabilisticActor(
        module=module,
        in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[ACTION_KEY],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": 0.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
    )


def make_critic(
    env_info: dict[str, Any], cells: int, depth: int, per_agent: bool = False, pool_cells: int = 64
) -> TensorDictModule:
    """The centralised critic as a module ``"state" (+ own observation) → ("agents", "state_value")``."""
    in_keys: list[Any] = ["state", OBS_KEY] if per_agent else ["state"]
    net = CriticNet(env_info, cells, depth, per_agent, pool_cells)
    return TensorDictModule(net, in_keys=in_keys, out_keys=[VALUE_KEY])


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
