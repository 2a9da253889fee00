"""SPIN's frozen neural mapper (stage 2 of the contract): 2-D signal -> 5 basis behaviours.

The mapper is a fixed MLP ``softmax(W2 @ relu(W1 @ s + b1) + b2)`` on the raw 2-D signal
``s`` (arena units, no normalisation), with outputs in the order ``[N, S, E, W, pin]``. Two
weight sets ship with the package:

- ``"paper"``: the prototype's weights, with which the paper's SPIN numbers were made
  (about 64% argmax agreement with the training targets);
- ``"trained"``: the same architecture trained by ``python -m spin_policies.train_mapper
  --recipe better`` (see ``docs/mapper.md``), with a much higher agreement.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from importlib import resources
from typing import Literal

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BEHAVIOURS",
    "Mapper",
    "argmax_agreement",
    "load_mapper",
    "mapper_targets",
    "sample_mapper_inputs",
]

BEHAVIOURS: tuple[str, ...] = ("N", "S", "E", "W", "pin")
"""Output order of the mapper and of SPIN's behaviour distribution."""

MapperName = Literal["paper", "trained"]

# Stage-2 targets of the contract, rows in BEHAVIOURS order.
_TARGETS = {
    "pin": (0.05, 0.05, 0.05, 0.05, 0.80),
    "N": (0.70, 0.05, 0.10, 0.10, 0.05),
    "S": (0.05, 0.70, 0.10, 0.10, 0.05),
    "E": (0.10, 0.10, 0.70, 0.05, 0.05),
    "W": (0.10, 0.10, 0.05, 0.70, 0.05),
}
PIN_RADIUS = 20.0
"""Offsets shorter than this are labelled "pin" (hold position)."""


@dataclass(frozen=True, eq=False)
class Mapper:
    """A 2 -> H (ReLU) -> 5 softmax MLP, ``p = softmax(W2 @ relu(W1 @ s + b1) + b2)``.

    Attributes:
        W1: (H, 2) first-layer weights, applied to the raw signal ``s = (s_x, s_y)``.
        b1: (H,) first-layer biases.
        W2: (5, H) output weights, rows in the order ``[N, S, E, W, pin]``.
        b2: (5,) output biases.

    The arrays are stored as read-only float64 copies.
    """

    W1: NDArray[np.float64]
    b1: NDArray[np.float64]
    W2: NDArray[np.float64]
    b2: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("W1", "b1", "W2", "b2"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or inf")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        hidden = self.W1.shape[0] if self.W1.ndim == 2 else -1
        expected = {"W1": (hidden, 2), "b1": (hidden,), "W2": (5, hidden), "b2": (5,)}
        for name, shape in expected.items():
            if hidden < 1 or getattr(self, name).shape != shape:
                raise ValueError(
                    f"{name} must have shape {shape} (W1 (H, 2), b1 (H,), W2 (5, H), b2 (5,)), "
                    f"got {getattr(self, name).shape}"
                )

    @property
    def hidden_size(self) -> int:
        """Number of hidden units H."""
        return int(self.W1.shape[0])

    def logits(self, signal: ArrayLike) -> NDArray[np.float64]:
        """Pre-softmax outputs.

        Args:
            signal: (N, 2) or (2,) raw signals ``s``.

        Returns:
            (N, 5) or (5,) logits in the order ``[N, S, E, W, pin]``.
        """
        s = np.asarray(signal, dtype=np.float64)
        if s.shape[-1:] != (2,) or s.ndim > 2:
            raise ValueError(f"signal must have shape (N, 2) or (2,), got {s.shape}")
        hidden = np.maximum(s @ self.W1.T + self.b1, 0.0)
        return hidden @ self.W2.T + self.b2

    def __call__(self, signal: ArrayLike) -> NDArray[np.float64]:
        """Behaviour probabilities.

        Args:
            signal: (N, 2) or (2,) raw signals ``s``.

        Returns:
            (N, 5) or (5,) probabilities in the order ``[N, S, E, W, pin]``, rows summing to 1.
        """
        s = np.asarray(signal, dtype=np.float64)
        if s.shape[-1:] != (2,) or s.ndim > 2:
            raise ValueError(f"signal must have shape (N, 2) or (2,), got {s.shape}")
        probs = _forward(np.ascontiguousarray(s.reshape(-1, 2)), self.W1, self.b1, self.W2, self.b2)
        return probs if s.ndim == 2 else probs[0]

    def to_npz_bytes(self) -> bytes:
        """The weights as an ``.npz`` archive with keys ``W1, b1, W2, b2``."""
        buf = io.BytesIO()
        np.savez(buf, W1=self.W1, b1=self.b1, W2=self.W2, b2=self.b2)
        return buf.getvalue()


@numba.njit(cache=True, nogil=True)
def _forward(
    s: NDArray[np.float64],
    w1: NDArray[np.float64],
    b1: NDArray[np.float64],
    w2: NDArray[np.float64],
    b2: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``softmax(W2 @ relu(W1 @ s + b1) + b2)`` per row of ``s`` ``(N, 2)`` → ``(N, 5)``.

    Compiled: SPIN calls it every step on a few rows, where ten array operations cost more
    than the arithmetic. Sums run in index order, biases added last; the softmax subtracts the row's maximum.
    """
    n, hidden, outs = len(s), len(b1), len(b2)
    out = np.empty((n, outs))
    h = np.empty(hidden)
    for i in range(n):
        for j in range(hidden):
            h[j] = max(w1[j, 0] * s[i, 0] + w1[j, 1] * s[i, 1] + b1[j], 0.0)
        top = -np.inf
        for k in range(outs):
            z = 0.0
            for j in range(hidden):
                z += w2[k, j] * h[j]
            z += b2[k]
            out[i, k] = z
            top = max(top, z)
        total = 0.0
        for k in range(outs):
            out[i, k] = math.exp(out[i, k] - top)
            total += out[i, k]
        for k in range(outs):
            out[i, k] /= total
    return out


def load_mapper(name: MapperName = "paper") -> Mapper:
    """Load a mapper shipped with the package.

    Args:
        name: ``"paper"`` (the prototype's weights, for reproducing the paper's tables) or
            ``"trained"`` (the better-trained weights of ``docs/mapper.md``).

    Returns:
        The frozen :class:`Mapper`.
    """
    if name not in ("paper", "trained"):
        raise ValueError(f"name must be 'paper' or 'trained', got {name!r}")
    data = resources.files("spin_policies").joinpath("data").joinpath(f"mapper_{name}.npz").read_bytes()
    with np.load(io.BytesIO(data)) as npz:
        return Mapper(W1=npz["W1"], b1=npz["b1"], W2=npz["W2"], b2=npz["b2"])


def sample_mapper_inputs(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """Synthetic training offsets ``o = (50, 50) - U[0, 100]²``.

    Args:
        rng: the generator to draw from (one ``uniform`` call of shape (n, 2)).
        n: number of samples.

    Returns:
        (n, 2) offsets ``o[i] = (o_x, o_y)``.
    """
    if n < 1:
        raise ValueError(f"n must be a positive int, got {n}")
    return 50.0 - rng.uniform(0.0, 100.0, size=(n, 2))


def mapper_targets(offsets: ArrayLike) -> NDArray[np.float64]:
    """Stage-2 target distributions for offsets ``o``.

    ``||o|| < 20`` -> pin ``[.05, .05, .05, .05, .80]``; otherwise the dominant axis:
    ``|o_y| > |o_x|`` -> N ``[.70, .05, .10, .10, .05]`` if ``o_y > 0`` else S
    ``[.05, .70, .10, .10, .05]``; else E ``[.10, .10, .70, .05, .05]`` if ``o_x > 0`` else W
    ``[.10, .10, .05, .70, .05]``.

    Args:
        offsets: (N, 2) offsets ``o = (o_x, o_y)``.

    Returns:
        (N, 5) target distributions in the order ``[N, S, E, W, pin]``.
    """
    o = np.asarray(offsets, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != 2:
        raise ValueError(f"offsets must have shape (N, 2), got {o.shape}")
    ox, oy = o[:, 0], o[:, 1]
    vertical = np.abs(oy) > np.abs(ox)
    label = np.where(vertical, np.where(oy > 0, 0, 1), np.where(ox > 0, 2, 3))
    label = np.where(np.hypot(ox, oy) < PIN_RADIUS, 4, label)
    table = np.array([_TARGETS[b] for b in BEHAVIOURS])
    return table[label]


def argmax_agreement(mapper: Mapper, n: int = 100_000, seed: int = 0) -> float:
    """Share of synthetic offsets on which the mapper's argmax equals the target's argmax.

    Args:
        mapper: the mapper to score.
        n: number of offsets ``o = (50, 50) - U[0, 100]²``.
        seed: seed of ``np.random.default_rng`` that draws them.

    Returns:
        The agreement in [0, 1].
    """
    o = sample_mapper_inputs(np.random.default_rng(seed), n)
    return float(np.mean(np.argmax(mapper(o), axis=1) == np.argmax(mapper_targets(o), axis=1)))
