"""The plain-torch actor against TorchRL's and TensorDict's modules it stands in for.

A trained policy acts through :mod:`mappo_training.actor` without importing TorchRL; these
tests build the same network from ``MultiAgentMLP(share_params=True)`` and
``NormalParamExtractor`` and require the same parameters from the same seed, the same state
dict keys, and bit-identical outputs, so that every checkpoint means the same to both.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from tensordict.nn import NormalParamExtractor
from torch import nn
from torchrl.modules import MultiAgentMLP

from mappo_training.actor import FixedScale as Scale
from mappo_training.actor import GaussianHead, SharedMLP, actor_net, observation_scaling, zero_loc_outputs


def torchrl_actor(info: dict, cells: int, depth: int, initial_scale: float) -> nn.Sequential:
    return nn.Sequential(
        Scale(*observation_scaling(info)),
        MultiAgentMLP(
            n_agent_inputs=info["obs_dim"],
            n_agent_outputs=10,
            n_agents=info["n_agents"],
            centralized=False,
            share_params=True,
            depth=depth,
            num_cells=cells,
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(scale_mapping=f"biased_softplus_{initial_scale}"),
    )


INFO = {
    "n_agents": 7,
    "n_targets": 1,
    "k_max": 6,
    "obs_dim": 30,
    "arena_size": 100.0,
    "max_speed": 5.0,
    "sense_radius": 20.0,
}


@pytest.mark.parametrize(("cells", "depth", "initial_scale"), [(64, 2, 0.6), (32, 1, 1.0), (16, 3, 0.05)])
def test_same_parameters_keys_and_outputs_as_torchrls_modules(cells: int, depth: int, initial_scale: float) -> None:
    torch.manual_seed(3)
    ours = actor_net(INFO, cells, depth, initial_scale)
    after_ours = torch.rand(4)
    torch.manual_seed(3)
    theirs = torchrl_actor(INFO, cells, depth, initial_scale)
    after_theirs = torch.rand(4)
    assert torch.equal(after_ours, after_theirs)  # the same draws from the random stream
    assert list(ours.state_dict()) == list(theirs.state_dict())
    for key, value in theirs.state_dict().items():
        assert torch.equal(ours.state_dict()[key], value), key
    obs = torch.randn(5, 3, INFO["n_agents"], INFO["obs_dim"]) * 40.0
    for got, want in zip(ours(obs), theirs(obs), strict=True):
        assert got.shape == (5, 3, INFO["n_agents"], 5)
        assert torch.equal(got, want)


def test_the_head_gives_the_initial_scale_at_zero_and_never_less_than_its_floor() -> None:
    head = GaussianHead(0.6)
    loc, scale = head(torch.zeros(2, 10))
    assert torch.equal(loc, torch.zeros(2, 5))
    torch.testing.assert_close(scale, torch.full((2, 5), 0.6))
    _, tiny = head(torch.full((1, 10), -1e4))
    assert torch.equal(tiny, torch.full((1, 5), 0.01))  # softplus → 0, plus its minimum
    assert torch.equal(NormalParamExtractor("biased_softplus_0.6")(torch.full((1, 10), -1e4))[1], tiny)


def test_zero_loc_outputs_zeroes_only_the_five_loc_rows_of_the_last_layer() -> None:
    net = actor_net(INFO, 16, 2, 0.6)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    zero_loc_outputs(net)
    last = next(m for m in net if isinstance(m, SharedMLP)).params[-1]
    assert torch.equal(last.weight[:5], torch.zeros(5, 16)) and torch.equal(last.bias[:5], torch.zeros(5))
    assert torch.equal(last.weight[5:], before["1.params.4.weight"][5:])
    changed = [k for k in before if not torch.equal(before[k], net.state_dict()[k])]
    assert changed == ["1.params.4.weight", "1.params.4.bias"]


@pytest.mark.slow
def test_a_shipped_policy_acts_without_importing_torchrl_or_tensordict() -> None:
    code = (
        "import sys, spin_envs, spin_policies\n"
        "env = spin_envs.make('spin/Coverage-v0')\n"
        "policy = spin_policies.make('mappo', env)\n"
        "obs, _ = env.reset(seed=0)\n"
        "policy.act(obs)\n"
        "print(sorted(m for m in ('torchrl', 'tensordict') if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
