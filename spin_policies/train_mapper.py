"""Offline training of SPIN's 2 -> 8 -> 5 mapper (numpy only, seeded, seconds of CPU).

Usage::

    python -m spin_policies.train_mapper --recipe paper --seed 0 --out mapper.npz
    python -m spin_policies.train_mapper --recipe better --seed 0 \\
        --out spin_policies/data/mapper_trained.npz

Recipes (both minimise the cross-entropy to the stage-2 targets of
:func:`spin_policies.mapper.mapper_targets` on ``o = (50, 50) - U[0, 100]²``):

- ``paper``: the prototype's recipe. Weights ``N(0, 0.1²)``, biases 0; 5000 "epochs", each
  one plain SGD step on one fresh sample, learning rate 0.02, gradient ``p - ν`` at the
  logits; raw inputs (no normalisation). It reaches only ~64% argmax agreement.
- ``better``: inputs scaled by 1/50 (the scale is folded back into ``W1`` afterwards, so the
  shipped mapper still reads raw signals), He-initialised weights, Adam on minibatches of
  fresh samples with a cosine learning-rate decay, and a few seeded restarts of which the one
  with the best agreement on a held-out sample is kept.

The weights are written atomically (a temporary file in the target folder, then
``os.replace``) as an ``.npz`` with keys ``W1 (8, 2), b1 (8,), W2 (5, 8), b2 (5,)``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from spin_policies.mapper import Mapper, argmax_agreement, mapper_targets, sample_mapper_inputs

__all__ = ["BetterRecipe", "PaperRecipe", "main", "save_mapper", "train_better", "train_paper"]

Params = dict[str, NDArray[np.float64]]


@dataclass(frozen=True)
class PaperRecipe:
    """The prototype's recipe for SPIN's stage-2 mapper (docs/mapper.md)."""

    hidden: int = 8
    """Hidden units."""
    epochs: int = 5000
    """Number of SGD steps, one fresh sample each."""
    lr: float = 0.02
    """Learning rate of plain SGD."""
    init_std: float = 0.1
    """Standard deviation of the normal weight initialisation (biases start at 0)."""

    def __post_init__(self) -> None:
        for name in ("hidden", "epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive int, got {getattr(self, name)}")
        if not self.lr > 0 or not self.init_std > 0:
            raise ValueError(f"lr and init_std must be > 0, got {self.lr} and {self.init_std}")


@dataclass(frozen=True)
class BetterRecipe:
    """A stronger recipe for the same 2 -> 8 -> 5 architecture."""

    hidden: int = 8
    """Hidden units (keep 8: the mapper's architecture is part of the contract)."""
    steps: int = 6000
    """Adam steps per restart."""
    batch_size: int = 256
    """Fresh samples per step."""
    lr: float = 0.05
    """Peak Adam learning rate, decayed to 0 by a cosine schedule."""
    input_scale: float = 50.0
    """Inputs are divided by this during training; folded into ``W1`` at the end."""
    restarts: int = 4
    """Independent initialisations; the best on the held-out sample is kept."""
    holdout: int = 20_000
    """Size of the held-out sample that picks the restart."""

    def __post_init__(self) -> None:
        for name in ("hidden", "steps", "batch_size", "restarts", "holdout"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive int, got {getattr(self, name)}")
        if not self.lr > 0 or not self.input_scale > 0:
            raise ValueError(f"lr and input_scale must be > 0, got {self.lr} and {self.input_scale}")


def _forward(params: Params, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Hidden activations (n, H) and softmax outputs (n, 5) for inputs x (n, 2)."""
    hidden = np.maximum(x @ params["W1"].T + params["b1"], 0.0)
    z = hidden @ params["W2"].T + params["b2"]
    z = np.exp(z - z.max(axis=1, keepdims=True))
    return hidden, z / z.sum(axis=1, keepdims=True)


def _gradients(params: Params, x: NDArray[np.float64], nu: NDArray[np.float64]) -> Params:
    """Mean cross-entropy gradients; the logit gradient is ``p - ν``."""
    hidden, p = _forward(params, x)
    g_z = (p - nu) / x.shape[0]
    g_h = (g_z @ params["W2"]) * (hidden > 0)
    return {"W1": g_h.T @ x, "b1": g_h.sum(axis=0), "W2": g_z.T @ hidden, "b2": g_z.sum(axis=0)}


def train_paper(seed: int, recipe: PaperRecipe = PaperRecipe()) -> Mapper:
    """Train with the prototype's recipe.

    Args:
        seed: seed of ``np.random.default_rng``; it draws ``W1``, then ``W2``, then one
            sample per epoch.
        recipe: the recipe's constants.

    Returns:
        The trained :class:`Mapper`.
    """
    rng = np.random.default_rng(seed)
    h = recipe.hidden
    params = {
        "W1": rng.normal(0.0, recipe.init_std, size=(h, 2)),
        "b1": np.zeros(h),
        "W2": rng.normal(0.0, recipe.init_std, size=(5, h)),
        "b2": np.zeros(5),
    }
    for _ in range(recipe.epochs):
        o = sample_mapper_inputs(rng, 1)
        grads = _gradients(params, o, mapper_targets(o))
        for key in params:
            params[key] -= recipe.lr * grads[key]
    return Mapper(**params)


def _train_better_once(rng: np.random.Generator, recipe: BetterRecipe) -> Mapper:
    h = recipe.hidden
    params = {
        "W1": rng.normal(0.0, np.sqrt(2.0 / 2), size=(h, 2)),
        "b1": np.zeros(h),
        "W2": rng.normal(0.0, np.sqrt(2.0 / h), size=(5, h)),
        "b2": np.zeros(5),
    }
    first = {k: np.zeros_like(v) for k, v in params.items()}
    second = {k: np.zeros_like(v) for k, v in params.items()}
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    for step in range(1, recipe.steps + 1):
        o = sample_mapper_inputs(rng, recipe.batch_size)
        grads = _gradients(params, o / recipe.input_scale, mapper_targets(o))
        lr = 0.5 * recipe.lr * (1.0 + np.cos(np.pi * (step - 1) / recipe.steps))
        for key in params:
            first[key] = beta1 * first[key] + (1 - beta1) * grads[key]
            second[key] = beta2 * second[key] + (1 - beta2) * grads[key] ** 2
            m_hat = first[key] / (1 - beta1**step)
            v_hat = second[key] / (1 - beta2**step)
            params[key] -= lr * m_hat / (np.sqrt(v_hat) + eps)
    # W1 @ (o / scale) == (W1 / scale) @ o: the shipped mapper reads raw signals.
    return Mapper(W1=params["W1"] / recipe.input_scale, b1=params["b1"], W2=params["W2"], b2=params["b2"])


def train_better(seed: int, recipe: BetterRecipe = BetterRecipe()) -> Mapper:
    """Train with the ``better`` recipe (see the module docstring).

    Args:
        seed: root seed; restart r uses the r-th child of ``np.random.SeedSequence(seed)``,
            and the held-out sample is drawn from one more child.
        recipe: the recipe's constants.

    Returns:
        The restart with the best held-out argmax agreement.
    """
    children = np.random.SeedSequence(seed).spawn(recipe.restarts + 1)
    holdout_seed = int(children[-1].generate_state(1)[0])
    best: tuple[float, Mapper] | None = None
    for child in children[:-1]:
        mapper = _train_better_once(np.random.default_rng(child), recipe)
        score = argmax_agreement(mapper, n=recipe.holdout, seed=holdout_seed)
        if best is None or score > best[0]:
            best = (score, mapper)
    assert best is not None
    return best[1]


def save_mapper(mapper: Mapper, path: str | os.PathLike[str]) -> Path:
    """Write the weights atomically: a temporary file beside ``path``, then ``os.replace``.

    Args:
        mapper: the weights to write.
        path: destination ``.npz`` file; its folder must exist.

    Returns:
        The destination path.
    """
    out = Path(path)
    if not out.parent.is_dir():
        raise ValueError(f"out must be in an existing folder, got {str(out)!r}")
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(mapper.to_npz_bytes())
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; a data file should be world-readable
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def train(recipe: Literal["paper", "better"], seed: int) -> Mapper:
    """Train with the named recipe and its default constants."""
    if recipe == "paper":
        return train_paper(seed)
    if recipe == "better":
        return train_better(seed)
    raise ValueError(f"recipe must be 'paper' or 'better', got {recipe!r}")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; prints the argmax agreement of the trained weights."""
    parser = argparse.ArgumentParser(prog="python -m spin_policies.train_mapper", description=__doc__.split("\n")[0])
    parser.add_argument("--recipe", choices=("paper", "better"), required=True, help="training recipe")
    parser.add_argument("--seed", type=int, required=True, help="seed of the training generator")
    parser.add_argument("--out", type=Path, required=True, help="destination .npz (written atomically)")
    parser.add_argument("--eval-samples", type=int, default=100_000, help="offsets used to score the result")
    parser.add_argument("--eval-seed", type=int, default=12345, help="seed of the scoring offsets")
    args = parser.parse_args(argv)
    mapper = train(args.recipe, args.seed)
    save_mapper(mapper, args.out)
    score = argmax_agreement(mapper, n=args.eval_samples, seed=args.eval_seed)
    print(
        f"recipe={args.recipe} seed={args.seed} out={args.out} "
        f"argmax_agreement={score:.4f} (n={args.eval_samples}, eval_seed={args.eval_seed})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
