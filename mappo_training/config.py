"""The trainer's frozen configuration (one dataclass, a docstring per field, CleanRL style)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import spin_envs
from spin_envs.config import FaultConfig, is_number, require

#: The trainer's evaluation seeds. Training seeds are >= 10**6, so they never meet these nor the
#: leaderboard's seeds (0 … 4).
EVAL_SEEDS = (100, 101, 102, 103, 104)

#: Per-agent credits of Coverage (``TrainConfig.coverage_credit``).
COVERAGE_CREDITS = ("difference", "centroid")

#: Actor inputs beyond the env's observation (``TrainConfig.actor_features``): name → extra
#: dimensions per agent (``actor.CentroidFeature`` builds ``"centroid"``;
#: ``actor.NearestFirstTargets`` reorders the target slots for ``"nearest_first"``).
ACTOR_FEATURES = {"none": 0, "centroid": 2, "nearest_first": 0}

#: The swarm sizes each shipped policy (``mappo_training/checkpoints/{scenario}.pt``) was validated on
#: in the 100 × 100 arena, the ``validated_n`` its file records (a test keeps the two equal); kept here
#: too so that the leaderboard plans MAPPO's cells without importing torch.
SHIPPED_VALIDATED_N: dict[str, tuple[int, int]] = {
    "tracking": (10, 100),
    "coverage": (10, 100),
    "multi_goal": (10, 100),
}

#: Per-scenario defaults on top of :class:`TrainConfig`'s (``TrainConfig.for_scenario``, and so
#: ``spin-mappo-train``): Multi-Goal's actor sees its goals nearest first, and learns at 10⁻³.
SCENARIO_DEFAULTS: dict[str, dict[str, Any]] = {"multi_goal": {"actor_features": "nearest_first", "lr": 1e-3}}

#: Where the learner runs (``TrainConfig.device``): ``"auto"`` is ``"cuda"`` when torch sees a GPU, else ``"cpu"``.
DEVICES = ("cpu", "cuda", "auto")

#: Training episode ``j`` is reset with ``(seed + 1) * TRAIN_SEED_STRIDE + j``.
TRAIN_SEED_STRIDE = 10**6


@dataclass(frozen=True)
class TrainConfig:
    """MAPPO hyper-parameters and run settings.

    One iteration collects exactly one episode (``max_cycles`` steps) in each of the
    ``n_envs`` env copies, so ``frames_per_batch = n_envs · max_cycles`` team frames
    (each holding ``n_agents`` agent samples for the shared actor).
    """

    scenario: str = field(default_factory=lambda: spin_envs.scenario_names()[0])
    """Short name of a registered scenario (``spin_envs.scenario_names()``); default the first
    registered, Tracking."""

    n_agents: int = 10
    """Number of agents ``N``; the shared actor is trained for this ``N``."""

    total_frames: int = 230_400
    """Team frames (env steps of one copy) to collect in total; rounded up to whole iterations."""

    seed: int = 0
    """Run seed: torch RNG and training episode seeds ``(seed + 1)·10⁶ + j`` (never an evaluation seed)."""

    n_envs: int = 32
    """Env copies ``E`` stepped together inside one batched TorchRL env."""

    max_cycles: int = 120
    """Episode horizon (the env's ``max_cycles``)."""

    attrition_rate: float = 0.0
    """Fault of the training env (``spin_envs.config.FaultConfig``): probability that an agent fails
    permanently during an episode. Evaluation during training stays on the plain env."""

    stuck_rate: float = 0.0
    """Fault of the training env: probability that an agent's actuators stall during an episode."""

    byzantine_rate: float = 0.0
    """Fault of the training env: probability that an agent reports a displaced position to its peers."""

    obs_delay: int = 0
    """Fault of the training env: every observation is this many steps old."""

    link_loss: float = 0.0
    """Fault of the training env: probability that each peer slot of an observation is lost, per step."""

    ppo_epochs: int = 4
    """Passes of PPO over each collected batch."""

    minibatch_frames: int = 480
    """Team frames per minibatch (``× n_agents`` agent samples)."""

    lr: float = 1.5e-3
    """Adam learning rate (actor and critic)."""

    anneal_lr: bool = True
    """Decay the learning rate linearly to 10% of ``lr`` over ``total_frames``."""

    gamma: float = 0.95
    """Discount factor."""

    gae_lambda: float = 0.95
    """GAE λ."""

    clip_epsilon: float = 0.2
    """PPO ratio clip."""

    entropy_coeff: float = 1e-3
    """Weight of the (Monte-Carlo) entropy bonus of the TanhNormal policy."""

    critic_coeff: float = 0.5
    """Weight of the critic's loss."""

    max_grad_norm: float = 1.0
    """Gradient-norm clip, applied to actor and critic separately."""

    reward_scale: float = 0.1
    """Factor on the env's shaped team reward before GAE (keeps values near unit scale)."""

    overlap_penalty: float = 0.0
    """Weight of the training env's overlap penalty (``spin_envs`` ``WorldConfig.overlap_penalty``):
    each agent pays this for every peer it overlaps (the safety metrics' test, ``spin_envs.contacts``),
    the team reward loses the mean. Safer swarms, at the price of slower tracking and coverage
    (agents keep their distance instead of closing in). 0: the reward as it was. Evaluation during
    training stays on the plain env."""

    wall_penalty: float = 0.0
    """Weight of the training env's wall penalty (``WorldConfig.wall_penalty``): each agent whose body
    touches the arena's wall pays this, the team reward loses the mean. 0: the reward as it was."""

    penalty_clearance: float = 0.0
    """Extra body radius of the training env's penalties (``WorldConfig.penalty_clearance``): with
    ``c > 0`` a pair pays below a centre distance of ``2·(body_radius + c)`` and a body within
    ``body_radius + c`` of a wall, so near contacts are charged and agents learn to stop short of
    touching. 0: the penalties charge exactly the safety metrics' contacts."""

    agent_credit: bool = True
    """Credit agent ``i`` for its own part of the team reward (the scenario's ``agent_credit``:
    by default ``R + (D − d_i)/(10·s)``, whose mean over agents is the team reward, as in Tracking
    and MultiGoal; Coverage's is the difference reward ``R − R_{−i}``) and let the critic value each
    agent (``state()`` plus the agent's own observation). ``False``: the pure team reward and one
    team value for every agent."""

    coverage_credit: str = "difference"
    """The per-agent credit of the Coverage scenario with ``agent_credit``: ``"difference"`` (``R − R_{−i}``) or
    ``"centroid"`` (``R − ‖x_i − c_i‖/(10·s)``, ``c_i`` the centroid of agent ``i``'s Voronoi cell on
    the reward lattice: the direction of Lloyd's descent of the coverage cost)."""

    actor_features: str = "none"
    """Inputs of the shared actor beyond the env's observation: ``"none"``; ``"centroid"``, the
    vector to the agent's Voronoi-cell centroid computed from the broadcast positions
    (``actor.CentroidFeature``; the Coverage checkpoint uses it); or ``"nearest_first"``, the
    observation's target slots reordered nearest first (``actor.NearestFirstTargets``; the
    Multi-Goal checkpoint uses it, and :func:`scenario_defaults` makes it Multi-Goal's default)."""

    horizon_is_terminal: bool = True
    """Treat the fixed horizon as terminal in GAE: the critic sees ``t / T`` in ``state()``, so the
    horizon is part of the MDP and there is nothing to bootstrap past it."""

    actor_cells: int = 64
    """Width of the shared actor's hidden layers."""

    actor_depth: int = 2
    """Hidden layers of the actor."""

    critic_cells: int = 64
    """Width of the centralised critic's hidden layers."""

    critic_depth: int = 2
    """Hidden layers of the critic."""

    critic_pool_cells: int = 32
    """Width of the critic's per-agent embedding, pooled (mean and max over agents) into its team features."""

    zero_init_mean: bool = False
    """Start the actor's mean action at 0.5 on every component (zero acceleration) by zeroing the
    weights of the ``loc`` outputs, instead of a random initial drift."""

    initial_scale: float = 0.6
    """Initial standard deviation of the actor's pre-tanh Normal (``biased_softplus`` bias)."""

    checkpoint_every: int = 10
    """Write ``checkpoint.pt`` every this many iterations (and at the end)."""

    eval_every: int = 10
    """Deterministic evaluation on :data:`EVAL_SEEDS` every this many iterations (and at the end)."""

    snapshots: int = 0
    """Policy-only snapshots to keep along the run: at the end of the iterations closest to each
    fraction ``k / snapshots`` of the budget (``k = 1 … snapshots``), the actor is written atomically to
    ``OUT/snapshots/frames_{frames:09d}.pt``; 0 writes none."""

    device: str = "cpu"
    """Where the learner's networks and the collected batches live: ``"cpu"``, ``"cuda"`` or ``"auto"``
    (``"cuda"`` when ``torch.cuda.is_available()``, else ``"cpu"``). The envs step on the CPU either
    way and their arrays are moved to the device. Only checked against the machine when a trainer
    is built, so a checkpoint of a ``"cuda"`` run still reads on a machine without a GPU; a resume
    may change it (where the learner runs, not what it learns)."""

    eval_seeds: tuple[int, ...] = field(default=EVAL_SEEDS)
    """Seeds of the evaluation episodes; must be below 10⁶ so that training never uses them."""

    def __post_init__(self) -> None:
        names = spin_envs.scenario_names()
        require(self.scenario in names, "scenario", self.scenario, f"one of {names}")
        for name in (
            "n_agents",
            "total_frames",
            "n_envs",
            "max_cycles",
            "ppo_epochs",
            "minibatch_frames",
            "actor_cells",
            "actor_depth",
            "critic_cells",
            "critic_depth",
            "critic_pool_cells",
            "checkpoint_every",
            "eval_every",
        ):
            value = getattr(self, name)
            require(
                isinstance(value, int) and not isinstance(value, bool) and value >= 1, name, value, "an integer >= 1"
            )
        require(isinstance(self.seed, int) and self.seed >= 0, "seed", self.seed, "an integer >= 0")
        require(
            isinstance(self.snapshots, int) and not isinstance(self.snapshots, bool) and self.snapshots >= 0,
            "snapshots",
            self.snapshots,
            "an integer >= 0",
        )
        require(
            self.coverage_credit in COVERAGE_CREDITS,
            "coverage_credit",
            self.coverage_credit,
            f"one of {list(COVERAGE_CREDITS)}",
        )
        require(
            self.actor_features in ACTOR_FEATURES,
            "actor_features",
            self.actor_features,
            f"one of {list(ACTOR_FEATURES)}",
        )
        require(self.device in DEVICES, "device", self.device, f"one of {list(DEVICES)}")
        require(self.lr > 0, "lr", self.lr, "a number > 0")
        require(0 < self.gamma <= 1, "gamma", self.gamma, "a number in (0, 1]")
        require(0 <= self.gae_lambda <= 1, "gae_lambda", self.gae_lambda, "a number in [0, 1]")
        require(self.clip_epsilon > 0, "clip_epsilon", self.clip_epsilon, "a number > 0")
        require(self.entropy_coeff >= 0, "entropy_coeff", self.entropy_coeff, "a number >= 0")
        require(self.max_grad_norm > 0, "max_grad_norm", self.max_grad_norm, "a number > 0")
        require(self.reward_scale > 0, "reward_scale", self.reward_scale, "a number > 0")
        for name in ("overlap_penalty", "wall_penalty", "penalty_clearance"):
            value = getattr(self, name)
            require(is_number(value) and value >= 0, name, value, "a finite number >= 0")
        require(self.initial_scale > 0, "initial_scale", self.initial_scale, "a number > 0")
        require(
            self.minibatch_frames <= self.frames_per_batch,
            "minibatch_frames",
            self.minibatch_frames,
            f"at most frames_per_batch = n_envs * max_cycles = {self.frames_per_batch}",
        )
        seeds = tuple(self.eval_seeds)
        require(
            len(seeds) >= 1 and all(isinstance(s, int) and 0 <= s < TRAIN_SEED_STRIDE for s in seeds),
            "eval_seeds",
            self.eval_seeds,
            f"a non-empty tuple of integers in [0, {TRAIN_SEED_STRIDE})",
        )
        object.__setattr__(self, "eval_seeds", seeds)
        self.faults.check_horizon(self.max_cycles)

    @property
    def faults(self) -> FaultConfig:
        """The fault levels of the training env (validated: a bad level names itself and its range)."""
        return FaultConfig(**{name: getattr(self, name) for name in FaultConfig.field_names()})

    @property
    def penalties(self) -> dict[str, Any]:
        """The training env's safety-penalty weights, as ``spin_envs.make`` keywords."""
        return {
            "overlap_penalty": float(self.overlap_penalty),
            "wall_penalty": float(self.wall_penalty),
            "penalty_clearance": float(self.penalty_clearance),
        }

    @property
    def frames_per_batch(self) -> int:
        """Team frames per iteration: ``n_envs · max_cycles``."""
        return self.n_envs * self.max_cycles

    @property
    def n_iterations(self) -> int:
        """Iterations needed to reach ``total_frames``."""
        return -(-self.total_frames // self.frames_per_batch)

    @property
    def snapshot_iterations(self) -> tuple[int, ...]:
        """Iterations (1-based, ascending, distinct) after which a snapshot is written.

        Snapshot ``k`` goes to the iteration whose end is closest to ``k / snapshots`` of the
        budget (ties to the later one), so the last is always the final iteration; when
        ``snapshots`` exceeds the iterations, several fractions share one iteration.
        """
        n = self.n_iterations
        return tuple(
            sorted(
                {
                    max(1, min(n, (2 * k * n + self.snapshots) // (2 * self.snapshots)))
                    for k in range(1, self.snapshots + 1)
                }
            )
        )

    @property
    def train_seed_base(self) -> int:
        """Seed of training episode 0; episode ``j`` uses ``train_seed_base + j``."""
        return (self.seed + 1) * TRAIN_SEED_STRIDE

    @classmethod
    def for_scenario(cls, scenario: str, **overrides: Any) -> TrainConfig:
        """The config for ``scenario``: the field defaults, then :data:`SCENARIO_DEFAULTS`, then ``overrides``."""
        return cls.from_dict({"scenario": scenario, **SCENARIO_DEFAULTS.get(scenario, {}), **overrides})

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for checkpoints and logs)."""
        out = dataclasses.asdict(self)
        out["eval_seeds"] = list(self.eval_seeds)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; an unknown key is an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown TrainConfig field(s) {unknown}; valid fields: {sorted(names)}")
        data = dict(data)
        if "eval_seeds" in data:
            data["eval_seeds"] = tuple(data["eval_seeds"])
        return cls(**data)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)
