"""What the MAPPO trainer computes, beyond "the losses are finite".

GAE(γ, λ) against a hand-written loop, the batch normalisation of the advantages, one value
per team without agent credit, the gradient-norm clip of actor and critic, and a pinned
fingerprint of the weights after a tiny seeded run, whose logs must hold the learning-rate
schedule and losses it used and whose logged evaluation must be its saved policy played
through the env. Each runs in a few seconds.
"""

from __future__ import annotations

import csv
import math
from typing import Any

import numpy as np
import pytest
import torch
from torchrl.collectors import Collector

from mappo_training.config import TrainConfig
from mappo_training.trainer import Trainer

from .conftest import tiny_config

# 2 envs × 24 steps × 10 agents: 480 agent samples, enough for the normalisation statistics.
SHORT = dict(max_cycles=24, minibatch_frames=24)


def collect_batch(trainer: Trainer) -> Any:
    """One ``(E, T)`` batch collected by the trainer's own actor, as :meth:`Trainer.run` does."""
    cfg = trainer.config
    collector = Collector(
        trainer.env,
        trainer.actor,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=cfg.frames_per_batch,
        auto_register_policy_transforms=False,
    )
    data = next(iter(collector))
    collector.shutdown()
    return data


def loop_gae(
    reward: np.ndarray,
    value: np.ndarray,
    next_value: np.ndarray,
    done: np.ndarray,
    terminated: np.ndarray,
    gamma: float,
    lmbda: float,
) -> np.ndarray:
    """GAE written out as the textbook recursion, one env and agent at a time.

    Args:
        reward: ``(E, T, N)`` reward of the transition ``t → t + 1``.
        value: ``(E, T, N)`` critic value at ``t``.
        next_value: ``(E, T, N)`` critic value at ``t + 1``.
        done: ``(E, T)`` an episode ends after step ``t`` (the recursion stops there).
        terminated: ``(E, T)`` it ends in a terminal state (no bootstrap from ``next_value``).
        gamma: Discount γ.
        lmbda: GAE λ.

    Returns:
        ``(E, T, N)`` advantages ``A_t = δ_t + γλ(1 − done_t) A_{t+1}``,
        ``δ_t = r_t + γ(1 − terminated_t) V_{t+1} − V_t``.
    """
    n_envs, horizon, n_agents = reward.shape
    adv = np.zeros_like(reward, dtype=np.float64)
    for e in range(n_envs):
        for i in range(n_agents):
            running = 0.0
            for t in reversed(range(horizon)):
                delta = reward[e, t, i] + gamma * (1.0 - terminated[e, t]) * next_value[e, t, i] - value[e, t, i]
                running = delta + gamma * lmbda * (1.0 - done[e, t]) * running
                adv[e, t, i] = running
    return adv


@pytest.mark.parametrize(
    "changes",
    [
        {},  # the defaults: γ = 0.99, λ = 0.95, the horizon terminal, per-agent credit
        {"gamma": 0.9, "gae_lambda": 0.6, "horizon_is_terminal": False, "reward_scale": 0.5},
        {"gae_lambda": 0.0, "agent_credit": False},
    ],
    ids=["defaults", "bootstrap-horizon", "lambda0-team-value"],
)
def test_prepare_batch_is_gae_of_the_configured_lambda(tmp_path, changes: dict[str, Any]) -> None:
    cfg = tiny_config("tracking", iterations=1, **SHORT, **changes)
    trainer = Trainer(cfg, tmp_path)
    data = collect_batch(trainer)
    horizon = data.shape[1]
    # An episode that ends mid-batch in env 0, so the recursion must stop there too.
    done_flags = data.get(("next", "done")).clone()
    done_flags[0, horizon // 2] = True
    data.set(("next", "done"), done_flags)
    raw_reward = data.get(("next", "agents", "reward"))[..., 0].double().numpy().copy()  # (E, T, N)
    with torch.no_grad():
        value = trainer.critic(data.clone()).get(("agents", "state_value"))[..., 0].double().numpy()
        next_value = trainer.critic(data.get("next").clone()).get(("agents", "state_value"))[..., 0].double().numpy()

    trainer.prepare_batch(data)

    done = data.get(("next", "done"))[..., 0].double().numpy()
    env_terminated = data.get(("next", "terminated"))[..., 0].double().numpy()
    terminated = done if cfg.horizon_is_terminal else env_terminated
    assert done[:, -1].all() and done[0, horizon // 2]
    # The horizon is a truncation in the env itself, so only the config makes it terminal.
    assert not env_terminated.any()
    reward = raw_reward * cfg.reward_scale
    np.testing.assert_allclose(data.get(("next", "agents", "reward"))[..., 0].numpy(), reward, rtol=1e-6)
    expected = loop_gae(reward, value, next_value, done, terminated, cfg.gamma, cfg.gae_lambda)

    value_target = data.get("value_target")[..., 0].double().numpy()
    np.testing.assert_allclose(value_target, expected + value, rtol=1e-4, atol=1e-5)
    # The loss sees the advantage normalised once over the whole batch (torch's unbiased std).
    normalised = (expected - expected.mean()) / expected.std(ddof=1)
    np.testing.assert_allclose(data.get("advantage")[..., 0].double().numpy(), normalised, rtol=1e-4, atol=1e-4)


def test_prepared_advantages_are_centred_and_unit_scale(tmp_path) -> None:
    trainer = Trainer(tiny_config("coverage", iterations=1, **SHORT, reward_scale=3.0), tmp_path)
    data = collect_batch(trainer)
    trainer.prepare_batch(data)
    adv = data.get("advantage").double()
    raw = data.get("value_target").double() - data.get(("agents", "state_value")).double()
    assert abs(float(adv.mean())) < 1e-6
    assert float(adv.std()) == pytest.approx(1.0, abs=1e-5)
    # The raw advantages are far from that scale, so the normalisation did the work.
    assert abs(float(raw.std()) - 1.0) > 0.1 or abs(float(raw.mean())) > 0.1


def test_team_credit_gives_every_agent_the_team_reward_and_one_value(tmp_path) -> None:
    trainer = Trainer(tiny_config("tracking", iterations=1, **SHORT, agent_credit=False), tmp_path)
    data = collect_batch(trainer)
    trainer.prepare_batch(data)
    for key in (("next", "agents", "reward"), ("agents", "state_value"), "value_target", "advantage"):
        per_agent = data.get(key)  # (E, T, N, 1)
        torch.testing.assert_close(per_agent, per_agent[..., :1, :].expand_as(per_agent), rtol=0, atol=0)
    # With agent credit the critic also reads each agent's own observation: the values differ.
    credited = Trainer(tiny_config("tracking", iterations=1, **SHORT), tmp_path / "credit")
    with torch.no_grad():
        values = credited.critic(collect_batch(credited)).get(("agents", "state_value"))
    assert float((values - values[..., :1, :]).abs().max()) > 1e-3


def _grad_norm(params: list[torch.nn.Parameter]) -> float:
    return math.sqrt(sum(float(p.grad.double().square().sum()) for p in params if p.grad is not None))


@pytest.mark.parametrize("max_grad_norm", [1.0, 0.25])
def test_update_clips_actor_and_critic_gradients_separately(tmp_path, max_grad_norm: float) -> None:
    # Huge loss weights make both networks' raw gradients far larger than the clip.
    cfg = tiny_config(
        "tracking", iterations=1, **SHORT, entropy_coeff=1e4, critic_coeff=1e4, max_grad_norm=max_grad_norm
    )
    trainer = Trainer(cfg, tmp_path)
    stepped = {id(p) for group in trainer.optimizer.param_groups for p in group["params"]}
    assert stepped == {id(p) for p in trainer.actor_params} | {id(p) for p in trainer.critic_params}
    assert not {id(p) for p in trainer.actor_params} & {id(p) for p in trainer.critic_params}
    norms: list[tuple[float, float]] = []
    trainer.optimizer.register_step_pre_hook(
        lambda *_: norms.append((_grad_norm(trainer.actor_params), _grad_norm(trainer.critic_params)))
    )
    trainer.run(progress=False)
    assert len(norms) == cfg.ppo_epochs * (cfg.frames_per_batch // cfg.minibatch_frames) == 2
    for actor_norm, critic_norm in norms:
        # Equal to the clip: the raw norm was larger and each network was scaled down on its own
        # (one clip over both would leave each below it).
        assert actor_norm == pytest.approx(max_grad_norm, rel=1e-4)
        assert critic_norm == pytest.approx(max_grad_norm, rel=1e-4)


# ----------------------------------------------------------------------------- pinned run

FINGERPRINT_CONFIG = TrainConfig(
    scenario="tracking",
    n_envs=2,
    max_cycles=24,
    ppo_epochs=2,
    minibatch_frames=16,  # 3 minibatches × 2 epochs × 3 iterations: 18 Adam steps, annealed lr
    actor_cells=16,
    critic_cells=16,
    critic_pool_cells=8,
    lr=1e-3,
    gamma=0.95,
    max_grad_norm=0.5,  # the actor's raw gradient norms here are 0.4-0.7: the clip acts on some steps
    total_frames=3 * 48,
    checkpoint_every=3,
    eval_every=3,
    eval_seeds=(100,),
)

# Sums over the learned parameters after FINGERPRINT_CONFIG's run (float64 accumulation of the
# float32 tensors in ``named_parameters`` order; the fixed input scalings are buffers, not counted):
# plain, of squares, and weighted by cos(flat index), which also sees a permutation or a sign flip.
# Any change to what the trainer computes (GAE, normalisation, clipping, loss weights, minibatch
# order, RNG use, initialisation) moves them far beyond the tolerance. To update them on purpose,
# after checking that the change is intended, run this test and paste the "got" values from its
# failure message.
PINNED_FINGERPRINT = {
    "actor_sum": 1.77291364,
    "actor_sumsq": 15.26384821,
    "actor_cos": 1.40401316,
    "critic_sum": -3.67355911,
    "critic_sumsq": 14.54492293,
    "critic_cos": -0.62588493,
}


def weight_fingerprint(nets: dict[str, torch.nn.Module]) -> dict[str, float]:
    """Three sums over the learned parameters of each named network."""
    out: dict[str, float] = {}
    for name, net in nets.items():
        flat = torch.cat([p.detach().double().reshape(-1) for _, p in net.named_parameters()])
        weights = torch.cos(torch.arange(flat.numel(), dtype=torch.float64))
        out[f"{name}_sum"] = round(float(flat.sum()), 8)
        out[f"{name}_sumsq"] = round(float(flat.square().sum()), 8)
        out[f"{name}_cos"] = round(float((flat * weights).sum()), 8)
    return out


@pytest.fixture(scope="module")
def pinned_run(tmp_path_factory) -> Trainer:
    """FINGERPRINT_CONFIG trained to the end."""
    trainer = Trainer(FINGERPRINT_CONFIG, tmp_path_factory.mktemp("pinned_run"))
    trainer.run(progress=False)
    return trainer


@pytest.mark.slow
@pytest.mark.xdist_group("pinned_run")  # the pinned run is trained once, on one worker
def test_tiny_seeded_run_reproduces_the_pinned_weights(pinned_run: Trainer) -> None:
    assert pinned_run.iteration == 3
    got = weight_fingerprint({"actor": pinned_run.actor_net, "critic": pinned_run.critic.module})
    # The tolerance only absorbs float32 rounding differences between machines.
    assert got == pytest.approx(PINNED_FINGERPRINT, rel=0, abs=2e-6), f"got {got}"


@pytest.mark.xdist_group("pinned_run")  # the pinned run is trained once, on one worker
def test_train_log_holds_the_schedule_and_losses_that_were_used(pinned_run: Trainer) -> None:
    cfg = pinned_run.config
    with open(pinned_run.out_dir / "train_log.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [int(r["frames"]) for r in rows] == [48, 96, 144]
    # Linear decay to 10% of lr over total_frames; each iteration uses the rate at its start.
    expected_lr = [cfg.lr * (1.0 - 0.9 * k * cfg.frames_per_batch / cfg.total_frames) for k in range(3)]
    assert [float(r["lr"]) for r in rows] == pytest.approx(expected_lr, rel=1e-6)
    assert [g["lr"] for g in pinned_run.optimizer.param_groups] == pytest.approx([expected_lr[-1]])
    for r in rows:
        # The logged entropy loss is the entropy bonus the loss used, −entropy_coeff · entropy.
        assert float(r["loss_entropy"]) == pytest.approx(-cfg.entropy_coeff * float(r["entropy"]), rel=1e-4)
        assert 0.0 <= float(r["clip_fraction"]) <= 1.0


@pytest.mark.xdist_group("pinned_run")  # the pinned run is trained once, on one worker
def test_logged_evaluation_is_the_saved_policy_played_through_the_env(pinned_run: Trainer) -> None:
    import spin_envs
    from mappo_training.policy import MappoPolicy

    cfg = pinned_run.config
    env = spin_envs.make(cfg.scenario, max_cycles=cfg.max_cycles)
    policy = MappoPolicy.from_checkpoint(pinned_run.checkpoint_path, env)
    obs, _ = env.reset(seed=cfg.eval_seeds[0])
    for _ in range(cfg.max_cycles):
        obs, *_ = env.step(policy.act(obs))
    assert not env.agents  # the episode is over
    final = env.unwrapped.task_metric()
    assert pinned_run.last_eval is not None and pinned_run.last_eval["iteration"] == 3
    assert pinned_run.last_eval["final_mean"] == pytest.approx(final, rel=1e-9)
    with open(pinned_run.out_dir / "eval_log.csv", newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["final_mean"]) == pytest.approx(final, rel=1e-5)  # written with 6 digits
