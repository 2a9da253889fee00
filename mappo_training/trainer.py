"""MAPPO on TorchRL 0.14: ``Collector`` over :class:`BatchedSwarmEnv`, ``ClipPPOLoss``, GAE.

One iteration = one episode in each of the ``n_envs`` copies (``n_envs · 120`` team
frames), then ``ppo_epochs`` passes of minibatch PPO. The advantage of every agent
comes from GAE on the team reward with the centralised critic's team value; it is
normalised once per batch (not per minibatch, hence ``normalize_advantage=False`` in
the loss). Outputs in ``out_dir``:

* ``checkpoint.pt``: written atomically every ``checkpoint_every`` iterations and at the end.
* ``train_log.csv``: one row per iteration (frames, returns, losses, entropy, lr, speed).
* ``eval_log.csv``: one row per evaluation (deterministic, on ``eval_seeds``).
* ``summary.json``: config, the device the learner ran on, wall time and the last evaluation.
* ``snapshots/frames_{frames:09d}.pt``: with ``snapshots=K``, the policy-only checkpoint at the
  iterations closest to each fraction ``k/K`` of the budget (``TrainConfig.snapshot_iterations``).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import set_composite_lp_aggregate
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from mappo_training.batched_env import BatchedSwarmEnv
from mappo_training.checkpoint import (
    CheckpointError,
    capture_rng_state,
    check_compatible,
    load_checkpoint,
    load_module_state,
    policy_payload,
    restore_rng_state,
    save_checkpoint,
)
from mappo_training.config import TrainConfig
from mappo_training.devices import check_backend_device, resolve_device
from mappo_training.distributed import check_backend, make_collector
from mappo_training.evaluate import evaluate_net
from mappo_training.networks import (
    ACTION_KEY,
    LOG_PROB_KEY,
    VALUE_KEY,
    actor_net,
    env_info_of,
    make_actor,
    make_critic,
    zero_loc_outputs,
)
from mappo_training.run_folder import CsvLog, require_empty, resumed_config

CHECKPOINT_NAME = "checkpoint.pt"
SNAPSHOT_DIR = "snapshots"
TRAIN_FIELDS = (
    "iteration",
    "frames",
    "wall_s",
    "episode_return",
    "final_reward",
    "loss_objective",
    "loss_critic",
    "loss_entropy",
    "entropy",
    "kl_approx",
    "clip_fraction",
    "lr",
    "frames_per_s",
    "collect_s",
    "update_s",
)
EVAL_FIELDS = (
    "iteration",
    "frames",
    "wall_s",
    "final_mean",
    "final_std",
    "initial_mean",
    "lloyd_final_mean",
    "lloyd_final_std",
    "lloyd_initial_mean",
    "return_mean",
)


class Trainer:
    """Builds the env, networks, loss and optimiser for a :class:`TrainConfig`.

    The networks, loss and batches live on ``config.device`` (resolved by
    :func:`~mappo_training.devices.resolve_device`, refused before ``out_dir`` is made); the env
    steps on the CPU and the collector moves its tensors there.

    Args:
        config: The run's configuration.
        out_dir: Folder for checkpoints and logs (created).
        env_threads: Threads of the collection env's compiled kernels (``None``: auto, see
            :class:`spin_envs.world.BatchedWorld`); not part of the config: the batches are the
            same bit for bit for any number.
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, env_threads: int | None = None) -> None:
        set_composite_lp_aggregate(False).set()
        self.config = cfg = config
        self.device = resolve_device(cfg.device)
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(cfg.seed)
        self.env = BatchedSwarmEnv(
            cfg.scenario,
            n_envs=cfg.n_envs,
            seed=cfg.train_seed_base,
            agent_credit=cfg.agent_credit,
            coverage_credit=cfg.coverage_credit,
            n_agents=cfg.n_agents,
            max_cycles=cfg.max_cycles,
            threads=env_threads,
            **cfg.penalties,
            **dataclasses.asdict(cfg.faults),
        )
        self.env_info = env_info_of(self.env.template)
        self.actor_net = actor_net(
            self.env_info, cfg.actor_cells, cfg.actor_depth, cfg.initial_scale, features=cfg.actor_features
        )
        if cfg.zero_init_mean:
            zero_loc_outputs(self.actor_net)
        # Moved before the loss is built: ClipPPOLoss keeps its own view of the parameters.
        self.actor_net.to(self.device)
        self.actor = make_actor(self.actor_net)
        self.critic = make_critic(
            self.env_info,
            cfg.critic_cells,
            cfg.critic_depth,
            per_agent=cfg.agent_credit,
            pool_cells=cfg.critic_pool_cells,
        ).to(self.device)
        self.loss = ClipPPOLoss(
            self.actor,
            self.critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            loss_critic_type="l2",
            normalize_advantage=False,
        )
        self.loss.set_keys(
            reward=("agents", "reward"),
            action=ACTION_KEY,
            sample_log_prob=LOG_PROB_KEY,
            value=VALUE_KEY,
            done=("agents", "done"),
            terminated=("agents", "terminated"),
        )
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.gae_lambda)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)
        self.actor_params = list(self.actor_net.parameters())
        self.critic_params = list(self.critic.parameters())
        self.iteration = 0
        self.frames = 0
        self.wall_s = 0.0
        self.last_eval: dict[str, Any] | None = None

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / CHECKPOINT_NAME

    # ------------------------------------------------------------ checkpoints
    def state_payload(self) -> dict[str, Any]:
        """Everything needed to resume (see :mod:`mappo_training.checkpoint`)."""
        return {
            "kind": "train",
            "scenario": self.config.scenario,
            "n_agents": self.config.n_agents,
            "obs_dim": self.env_info["obs_dim"],
            "env_info": self.env_info,
            "config": self.config.to_dict(),
            "device": str(self.device),
            "actor": self.actor_net.state_dict(),
            "critic": self.critic.module.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.iteration,
            "frames": self.frames,
            "wall_s": self.wall_s,
            # Iteration i plays episodes i·E … i·E + E − 1 (the collector has already reset the
            # copies for the next iteration when we save), so a resumed collector starts here.
            "episode_counter": self.iteration * self.config.n_envs,
            "rng": capture_rng_state(),
            "eval": self.last_eval,
        }

    def save(self) -> Path:
        """Write ``checkpoint.pt`` atomically."""
        return save_checkpoint(self.state_payload(), self.checkpoint_path)

    def save_snapshot(self) -> Path:
        """Write the policy-only checkpoint of the current iteration to ``snapshots/frames_{frames:09d}.pt``."""
        path = self.out_dir / SNAPSHOT_DIR / f"frames_{self.frames:09d}.pt"
        return save_checkpoint(policy_payload(self.state_payload()), path)

    def restore(self, payload: dict[str, Any]) -> None:
        """Load networks, optimiser, progress and RNG states from a training checkpoint."""
        if payload["kind"] != "train":
            raise CheckpointError("cannot resume from a policy-only checkpoint: it holds no critic or optimiser")
        where = f"checkpoint {self.checkpoint_path}"
        check_compatible(payload, self.config.scenario, self.config.n_agents, self.env_info["obs_dim"], where=where)
        load_module_state(self.actor_net, payload["actor"], where, "actor")
        load_module_state(self.critic.module, payload["critic"], where, "critic")
        load_module_state(self.optimizer, payload["optimizer"], where, "optimiser")
        self.iteration = int(payload["iteration"])
        self.frames = int(payload["frames"])
        self.wall_s = float(payload.get("wall_s", 0.0))
        self.last_eval = payload.get("eval")
        self.env.episode_counter = int(payload["episode_counter"])
        restore_rng_state(payload["rng"])

    # ---------------------------------------------------------------- training
    def _lr_at(self, frames: int) -> float:
        if not self.config.anneal_lr:
            return self.config.lr
        frac = min(frames / max(self.config.n_iterations * self.config.frames_per_batch, 1), 1.0)
        return self.config.lr * (1.0 - 0.9 * frac)

    def prepare_batch(self, data: Any) -> None:
        """Agent-level done flags, GAE and batch-normalised advantages, in place on ``(E, T)`` data.

        Sets ``("next", "agents", "done" | "terminated")`` ``(E, T, N, 1)`` from the team flags,
        multiplies ``("next", "agents", "reward")`` by ``reward_scale``, and writes
        ``"value_target"`` (GAE(γ, λ) advantage plus the critic's value) and ``"advantage"``,
        the same advantage centred and divided by its (unbiased) standard deviation over the batch.
        """
        shape = data.get(("next", "agents", "reward")).shape
        done = data.get(("next", "done")).unsqueeze(-1).expand(shape)
        terminated = (
            done if self.config.horizon_is_terminal else data.get(("next", "terminated")).unsqueeze(-1).expand(shape)
        )
        data.set(("next", "agents", "done"), done.clone())
        data.set(("next", "agents", "terminated"), terminated.clone())
        data.set(("next", "agents", "reward"), data.get(("next", "agents", "reward")) * self.config.reward_scale)
        with torch.no_grad():
            self.loss.value_estimator(
                data, params=self.loss.critic_network_params, target_params=self.loss.target_critic_network_params
            )
        adv = data.get("advantage")
        data.set("advantage", (adv - adv.mean()) / (adv.std() + 1e-8))

    def _update(self, data: Any) -> dict[str, float]:
        cfg = self.config
        flat = data.reshape(-1)
        sums: dict[str, float] = {}
        count = 0
        for _ in range(cfg.ppo_epochs):
            order = torch.randperm(flat.shape[0])
            for start in range(0, flat.shape[0] - cfg.minibatch_frames + 1, cfg.minibatch_frames):
                batch = flat[order[start : start + cfg.minibatch_frames]]
                out = self.loss(batch)
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.actor_params, cfg.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(self.critic_params, cfg.max_grad_norm)
                self.optimizer.step()
                for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "clip_fraction"):
                    sums[key] = sums.get(key, 0.0) + float(out[key].detach().mean())
                count += 1
        return {k: v / max(count, 1) for k, v in sums.items()}

    def evaluate(self) -> dict[str, Any]:
        """Deterministic evaluation on ``config.eval_seeds``."""
        cfg = self.config
        # On a CPU copy: the steps are one small batch each, and the numbers are those of the
        # saved policy, which MappoPolicy runs on the CPU.
        net = self.actor_net if self.device.type == "cpu" else copy.deepcopy(self.actor_net).cpu()
        return evaluate_net(net, cfg.scenario, cfg.eval_seeds, n_agents=cfg.n_agents, max_cycles=cfg.max_cycles)

    def run(
        self,
        progress: bool = True,
        stop_after_iterations: int | None = None,
        backend: str = "local",
        workers: int = 2,
        address: str | None = None,
    ) -> dict[str, Any]:
        """Train until ``total_frames``; returns the summary.

        Args:
            progress: Show a tqdm bar.
            stop_after_iterations: Stop after this many iterations of this call without a
                final checkpoint, as if the process had been killed (for tests).
            backend: Where to collect: ``"local"`` or ``"ray"`` (see :mod:`mappo_training.distributed`).
            workers: Ray workers, each stepping ``n_envs / workers`` copies (``ray`` only).
            address: A Ray cluster's address (``ray`` only); ``None`` starts a local Ray instance.
        """
        from tqdm import tqdm

        cfg = self.config
        check_backend_device(backend, self.device)
        start_iteration = self.iteration
        remaining = cfg.n_iterations - self.iteration
        train_log = CsvLog(self.out_dir / "train_log.csv", TRAIN_FIELDS, self.iteration)
        eval_log = CsvLog(self.out_dir / "eval_log.csv", EVAL_FIELDS, self.iteration)
        bar = tqdm(
            total=cfg.n_iterations * cfg.frames_per_batch,
            initial=self.frames,
            unit="frames",
            disable=not progress,
            desc=f"mappo {cfg.scenario}",
            dynamic_ncols=True,
        )
        summary: dict[str, Any] = {}
        if remaining > 0:
            rng_state = torch.get_rng_state()
            collector = make_collector(
                self.env,
                self.actor,
                cfg,
                remaining * cfg.frames_per_batch,
                self.iteration,
                backend=backend,
                workers=workers,
                address=address,
                device=self.device,
            )
            torch.set_rng_state(rng_state)  # building the collector must not shift the run's RNG stream
            snapshot_at = set(cfg.snapshot_iterations)
            tick = time.perf_counter()
            done_here = 0
            for data in collector:
                collected = time.perf_counter()
                reward = data.get(("next", "agents", "reward"))[..., 0].mean(-1)  # the team reward
                episode_return, final_reward = float(reward.sum(-1).mean()), float(reward[:, -1].mean())
                lr = self._lr_at(self.frames)
                for group in self.optimizer.param_groups:
                    group["lr"] = lr
                self.prepare_batch(data)
                stats = self._update(data)
                collector.update_policy_weights_()
                updated = time.perf_counter()
                self.iteration += 1
                self.frames += cfg.frames_per_batch
                now = time.perf_counter()
                self.wall_s += now - tick
                train_log.write(
                    {
                        "iteration": self.iteration,
                        "frames": self.frames,
                        "wall_s": round(self.wall_s, 2),
                        "episode_return": episode_return,
                        "final_reward": final_reward,
                        **stats,
                        "lr": lr,
                        "frames_per_s": cfg.frames_per_batch / max(now - tick, 1e-9),
                        "collect_s": collected - tick,
                        "update_s": updated - collected,
                    }
                )
                last = self.iteration == cfg.n_iterations
                if self.iteration % cfg.eval_every == 0 or last:
                    ev = self.evaluate()
                    self.last_eval = {"iteration": self.iteration, "frames": self.frames, **ev}
                    eval_log.write({k: self.last_eval.get(k, round(self.wall_s, 2)) for k in EVAL_FIELDS})
                    bar.set_postfix(eval_final=f"{ev['final_mean']:.3f}", ret=f"{episode_return:.1f}")
                done_here += 1
                if stop_after_iterations is not None and done_here >= stop_after_iterations and not last:
                    bar.update(cfg.frames_per_batch)
                    break
                if self.iteration % cfg.checkpoint_every == 0 or last:
                    self.save()
                if self.iteration in snapshot_at:
                    self.save_snapshot()
                bar.update(cfg.frames_per_batch)
                tick = time.perf_counter()
            collector.shutdown()
        bar.close()
        summary = {
            "scenario": cfg.scenario,
            "config": cfg.to_dict(),
            "device": str(self.device),
            "start_iteration": start_iteration,
            "iteration": self.iteration,
            "frames": self.frames,
            "wall_s": self.wall_s,
            "eval": self.last_eval,
        }
        if self.iteration == cfg.n_iterations:
            (self.out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary


def train(
    config: TrainConfig,
    out_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    stop_after_iterations: int | None = None,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    env_threads: int | None = None,
) -> dict[str, Any]:
    """Train (or resume) a MAPPO run.

    Args:
        config: Run configuration. On resume it must equal the checkpoint's, except
            ``total_frames`` (the new total, so a run can be extended; not below what is done).
        out_dir: Folder for ``checkpoint.pt`` and the logs; a fresh run needs it new or empty.
        resume: Continue from ``out_dir/checkpoint.pt`` (its iteration, optimiser and RNG states).
        progress: Show a tqdm bar.
        stop_after_iterations: See :meth:`Trainer.run`.
        backend: Where to collect (see :meth:`Trainer.run`); like ``workers`` and ``address``
            not part of the run's config, so a run may be resumed on another backend.
        workers: Ray workers, with ``backend="ray"``.
        address: A running Ray cluster's address, with ``backend="ray"``.
        env_threads: Threads of the local collection env's kernels (see :class:`Trainer`).

    Raises:
        RunFolderError: before anything is written, for a fresh run into a non-empty folder, or
            a resume with another scenario, another config field or fewer frames than done.
        CheckpointError: on resume, if the checkpoint is missing, unsafe, corrupt or for another env.
        ValueError: for ``config.device="cuda"`` where torch finds no GPU, or a GPU with ``backend="ray"``
            (:func:`mappo_training.devices.resolve_device`).
    """
    out = Path(out_dir)
    check_backend(backend, workers, config.n_envs)
    if resume:
        payload = load_checkpoint(out / CHECKPOINT_NAME)
        saved = TrainConfig.from_dict(payload["config"])
        trainer = Trainer(resumed_config(saved, config, out / CHECKPOINT_NAME, payload["iteration"]), out, env_threads)
        trainer.restore(payload)
    else:
        require_empty(out)
        trainer = Trainer(config, out, env_threads)
    return trainer.run(
        progress=progress,
        stop_after_iterations=stop_after_iterations,
        backend=backend,
        workers=workers,
        address=address,
    )
