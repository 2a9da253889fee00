"""The frozen mapper: shipped weights, inference, targets and the training script."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spin_policies import train_mapper
from spin_policies.mapper import Mapper, argmax_agreement, load_mapper, mapper_targets

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_prototype_n10.npz"


def loop_reference(mapper: Mapper, s: np.ndarray) -> np.ndarray:
    """softmax(W2 relu(W1 s + b1) + b2), one sample and one unit at a time."""
    out = np.empty((s.shape[0], 5))
    for n in range(s.shape[0]):
        hidden = [max(0.0, sum(mapper.W1[j, i] * s[n, i] for i in range(2)) + mapper.b1[j]) for j in range(8)]
        logits = [sum(mapper.W2[k, j] * hidden[j] for j in range(8)) + mapper.b2[k] for k in range(5)]
        top = max(logits)
        exps = [np.exp(z - top) for z in logits]
        out[n] = [e / sum(exps) for e in exps]
    return out


def test_paper_weights_are_the_prototypes():
    mapper = load_mapper("paper")
    with np.load(GOLDEN) as golden:
        for name in ("W1", "b1", "W2", "b2"):
            np.testing.assert_array_equal(getattr(mapper, name), golden[f"mapper_{name}"])


@pytest.mark.parametrize("name", ["paper", "trained"])
def test_inference_matches_plain_loop(name):
    mapper = load_mapper(name)
    s = np.random.default_rng(0).uniform(-80, 80, size=(50, 2))
    probs = mapper(s)
    np.testing.assert_allclose(probs, loop_reference(mapper, s), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0)
    np.testing.assert_allclose(mapper(s[3]), probs[3])


def test_weights_are_frozen_and_validated():
    mapper = load_mapper("paper")
    with pytest.raises(ValueError):
        mapper.W1[0, 0] = 1.0
    with pytest.raises(AttributeError):
        mapper.W1 = np.zeros((8, 2))  # type: ignore[misc]
    with pytest.raises(ValueError, match="W2 must have shape"):
        Mapper(W1=np.zeros((8, 2)), b1=np.zeros(8), W2=np.zeros((5, 7)), b2=np.zeros(5))
    with pytest.raises(ValueError, match="'paper' or 'trained'"):
        load_mapper("best")  # type: ignore[arg-type]


def test_targets_follow_the_contract():
    o = np.array([[0.0, 0.0], [19.9, 0.0], [0.0, 30.0], [5.0, -30.0], [30.0, 29.0], [-30.0, 10.0], [-25.0, 25.0]])
    labels = np.argmax(mapper_targets(o), axis=1)
    np.testing.assert_array_equal(labels, [4, 4, 0, 1, 2, 3, 3])  # a tie |o_x| = |o_y| goes to E/W
    np.testing.assert_allclose(mapper_targets(o)[2], [0.70, 0.05, 0.10, 0.10, 0.05])
    np.testing.assert_allclose(mapper_targets(o).sum(axis=1), 1.0)


def test_paper_mapper_agreement_is_the_reported_64_percent():
    assert argmax_agreement(load_mapper("paper"), n=50_000, seed=1) == pytest.approx(0.64, abs=0.02)


def test_trained_mapper_beats_paper():
    paper = argmax_agreement(load_mapper("paper"), n=50_000, seed=2)
    trained = argmax_agreement(load_mapper("trained"), n=50_000, seed=2)
    assert trained > 0.95 > paper + 0.2


@pytest.mark.slow
def test_paper_recipe_is_reproducible_by_seed(tmp_path):
    first, second = tmp_path / "a.npz", tmp_path / "b.npz"
    assert train_mapper.main(["--recipe", "paper", "--seed", "3", "--out", str(first), "--eval-samples", "1000"]) == 0
    train_mapper.main(["--recipe", "paper", "--seed", "3", "--out", str(second), "--eval-samples", "1000"])
    with np.load(first) as a, np.load(second) as b:
        assert sorted(a.files) == ["W1", "W2", "b1", "b2"]
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    other = train_mapper.train_paper(4)
    assert not np.array_equal(other.W1, np.load(first)["W1"])
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_better_recipe_is_reproducible_by_seed():
    recipe = train_mapper.BetterRecipe(steps=150, restarts=2, holdout=500)
    a, b = train_mapper.train_better(0, recipe), train_mapper.train_better(0, recipe)
    for key in ("W1", "b1", "W2", "b2"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_recipe_configs_reject_bad_values():
    with pytest.raises(ValueError, match="steps must be a positive int, got 0"):
        train_mapper.BetterRecipe(steps=0)
    with pytest.raises(ValueError, match="lr"):
        train_mapper.PaperRecipe(lr=-1.0)
