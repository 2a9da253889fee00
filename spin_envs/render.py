"""A small numpy rasteriser for ``rgb_array`` frames, and a pygame window for ``human``."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled
from numpy.typing import NDArray

from spin_envs import core
from spin_envs.scenarios.base import Scenario

BACKGROUND = np.array([250, 250, 247], np.uint8)
AGENT = np.array([31, 119, 180], np.uint8)
AGENT_RIM = np.array([16, 64, 104], np.uint8)
TARGET = np.array([214, 39, 40], np.uint8)
ANCHOR = np.array([44, 160, 44], np.uint8)
LINK = np.array([160, 172, 192], np.uint8)
WALL = np.array([60, 60, 60], np.uint8)


class Renderer:
    """Draws agents, targets or anchors, and sensing links on a square canvas.

    Args:
        arena_size: Arena side ``L``.
        body_radius: Agent radius in arena units.
        sense_radius: Links are drawn between agents closer than this.
        size: Canvas side in pixels.
        k_max: Peer slots per agent: an agent links to at most this many nearest peers.
    """

    def __init__(
        self, arena_size: float, body_radius: float, sense_radius: float, size: int = 480, k_max: int = 8
    ) -> None:
        self.arena_size, self.body_radius, self.sense_radius, self.size = arena_size, body_radius, sense_radius, size
        self.k_max = k_max
        self._screen: Any = None
        self._clock: Any = None

    def _pixels(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        # Arena y points up; image rows go down. Pixel centres sit at integer coordinates.
        scale = (self.size - 1) / self.arena_size
        return np.stack([points[:, 0] * scale, (self.arena_size - points[:, 1]) * scale], axis=1)

    def _coverage(self, centres: NDArray[np.float64], radius: float, width: float | None) -> NDArray[np.float32]:
        """Anti-aliased alpha ``(H, W)`` of filled discs (``width=None``) or rings of a line width."""
        alpha = np.zeros((self.size, self.size), np.float32)
        if len(centres) == 0:
            return alpha
        reach = int(np.ceil(radius + (width or 0.0) / 2 + 1.0))
        offs = np.arange(-reach, reach + 1)
        dx, dy = np.meshgrid(offs, offs)
        base = np.floor(centres).astype(np.int64)
        cols = (base[:, 0, None] + dx.ravel()[None, :]).ravel()
        rows = (base[:, 1, None] + dy.ravel()[None, :]).ravel()
        dist = np.hypot(cols - np.repeat(centres[:, 0], dx.size), rows - np.repeat(centres[:, 1], dx.size))
        if width is None:
            cover = np.clip(radius + 0.5 - dist, 0.0, 1.0)
        else:
            cover = np.clip(width / 2 + 0.5 - np.abs(dist - radius), 0.0, 1.0)
        ok = (cols >= 0) & (cols < self.size) & (rows >= 0) & (rows < self.size) & (cover > 0)
        np.maximum.at(alpha, (rows[ok], cols[ok]), cover[ok].astype(np.float32))
        return alpha

    def _lines(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float32]:
        """Soft one-pixel segments from ``a`` to ``b`` (bilinear splats every half pixel)."""
        alpha = np.zeros((self.size, self.size), np.float32)
        if len(a) == 0:
            return alpha
        steps = int(np.ceil(2 * np.linalg.norm(b - a, axis=1).max())) + 2
        t = np.linspace(0.0, 1.0, steps)
        pts = (a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]).reshape(-1, 2)
        base = np.floor(pts).astype(np.int64)
        frac = pts - base
        for ox in (0, 1):
            for oy in (0, 1):
                w = (frac[:, 0] if ox else 1 - frac[:, 0]) * (frac[:, 1] if oy else 1 - frac[:, 1])
                cols, rows = base[:, 0] + ox, base[:, 1] + oy
                ok = (cols >= 0) & (cols < self.size) & (rows >= 0) & (rows < self.size)
                np.maximum.at(alpha, (rows[ok], cols[ok]), np.minimum(1.0, 1.6 * w[ok]).astype(np.float32))
        return alpha

    @staticmethod
    def _blend(
        img: NDArray[np.float32], alpha: NDArray[np.float32], colour: NDArray[np.uint8], opacity: float = 1.0
    ) -> None:
        a = (alpha * opacity)[..., None]
        img *= 1.0 - a
        img += a * colour.astype(np.float32)

    def frame(
        self, positions: NDArray[np.float64], targets: NDArray[np.float64], scenario: Scenario[Any]
    ) -> NDArray[np.uint8]:
        """Render one frame ``(size, size, 3)`` uint8; the targets' colour follows ``scenario.target_kind``.

        Layers, bottom to top: sensing links (pairs in which one agent has the other in
        its observation's peer slots),
        target discs, agents (with a dark rim), then target rings, so that a target
        stays visible under a crowd of agents.
        """
        img = np.empty((self.size, self.size, 3), np.float32)
        img[:] = BACKGROUND
        scale = (self.size - 1) / self.arena_size
        px = self._pixels(positions)
        index, mask = core.nearest_peers(positions, self.sense_radius, self.k_max, self.arena_size)
        i, k = np.nonzero(mask)
        j = index[i, k]
        # A link for every pair in which at least one agent senses the other, drawn once.
        links = np.unique(np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1), axis=0)
        self._blend(img, self._lines(px[links[:, 0]], px[links[:, 1]]), LINK)
        # Anchors of a coverage task are reference points, not places to go: drawn apart.
        colour = ANCHOR if scenario.target_kind == "anchor" else TARGET
        tpx = self._pixels(targets)
        target_r = max(1.2 * self.body_radius * scale, 2.5)
        self._blend(img, self._coverage(tpx, target_r, None), colour, 0.45)
        agent_r = max(self.body_radius * scale, 1.5)
        self._blend(img, self._coverage(px, agent_r, None), AGENT)
        if agent_r >= 4:
            self._blend(img, self._coverage(px, agent_r - 0.75, 1.5), AGENT_RIM)
        self._blend(img, self._coverage(tpx, target_r, max(1.5, 0.2 * target_r)), colour)
        self._blend(img, self._coverage(tpx, max(1.0, 0.2 * target_r), None), colour)
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        out[[0, -1], :] = WALL
        out[:, [0, -1]] = WALL
        return out

    def show(self, frame: NDArray[np.uint8], fps: int) -> None:
        """Blit a frame to a pygame window (``render_mode="human"``)."""
        try:
            import pygame
        except ImportError as err:
            # Gymnasium's own error type, so that check_env and gymnasium users see the usual message.
            raise DependencyNotInstalled(
                "render_mode='human' needs pygame, which is not installed: pip install 'spin-bench[render]', "
                "or render with render_mode='rgb_array'. (gymnasium's check_env makes an env in every declared "
                "render mode, 'human' included; check_env(env, skip_render_check=True) checks the rest without it.)"
            ) from err
        if self._screen is None:
            pygame.init()
            self._screen = pygame.display.set_mode((self.size, self.size))
            pygame.display.set_caption("spin-bench")
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(fps)

    def close(self) -> None:
        """Close the window, if any."""
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None
