"""A small numpy rasteriser for ``rgb_array`` frames, and a pygame window for ``human``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from spin_envs import core

BACKGROUND = np.array([250, 250, 247], np.uint8)
AGENT = np.array([31, 119, 180], np.uint8)
TARGET = np.array([214, 39, 40], np.uint8)
ANCHOR = np.array([44, 160, 44], np.uint8)
LINK = np.array([190, 200, 215], np.uint8)
WALL = np.array([60, 60, 60], np.uint8)


class Renderer:
    """Draws agents, targets or anchors, and sensing links on a square canvas.

    Args:
        arena_size: Arena side ``L``.
        body_radius: Agent radius in arena units.
        sense_radius: Links are drawn between agents closer than this.
        size: Canvas side in pixels.
    """

    def __init__(self, arena_size: float, body_radius: float, sense_radius: float, size: int = 480) -> None:
        self.arena_size, self.body_radius, self.sense_radius, self.size = arena_size, body_radius, sense_radius, size
        self._screen: Any = None
        self._clock: Any = None

    def _pixels(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        # Arena y points up; image rows go down.
        scale = (self.size - 1) / self.arena_size
        return np.stack([points[:, 0] * scale, (self.arena_size - points[:, 1]) * scale], axis=1)

    def _disc(self, img: NDArray[np.uint8], centres: NDArray[np.float64], radius: float, colour: NDArray[np.uint8]) -> None:
        r = max(radius, 1.5)
        offs = np.arange(-int(np.ceil(r)), int(np.ceil(r)) + 1)
        dx, dy = np.meshgrid(offs, offs)
        keep = dx**2 + dy**2 <= r * r
        dx, dy = dx[keep], dy[keep]
        cols = (np.rint(centres[:, 0])[:, None] + dx[None, :]).astype(int).ravel()
        rows = (np.rint(centres[:, 1])[:, None] + dy[None, :]).astype(int).ravel()
        ok = (cols >= 0) & (cols < self.size) & (rows >= 0) & (rows < self.size)
        img[rows[ok], cols[ok]] = colour

    def _segments(self, img: NDArray[np.uint8], a: NDArray[np.float64], b: NDArray[np.float64]) -> None:
        if len(a) == 0:
            return
        t = np.linspace(0.0, 1.0, int(self.size * self.sense_radius / self.arena_size) + 2)
        pts = a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]
        cols = np.rint(pts[..., 0]).astype(int).ravel()
        rows = np.rint(pts[..., 1]).astype(int).ravel()
        ok = (cols >= 0) & (cols < self.size) & (rows >= 0) & (rows < self.size)
        img[rows[ok], cols[ok]] = LINK

    def frame(self, positions: NDArray[np.float64], targets: NDArray[np.float64], scenario: str) -> NDArray[np.uint8]:
        """Render one frame ``(size, size, 3)`` uint8."""
        img = np.empty((self.size, self.size, 3), np.uint8)
        img[:] = BACKGROUND
        img[[0, -1], :] = WALL
        img[:, [0, -1]] = WALL
        px = self._pixels(positions)
        index, mask = core.nearest_peers(positions, self.sense_radius, 8)
        i, k = np.nonzero(mask)
        j = index[i, k]
        keep = i < j
        self._segments(img, px[i[keep]], px[j[keep]])
        scale = (self.size - 1) / self.arena_size
        colour = ANCHOR if scenario == "coverage" else TARGET
        self._disc(img, self._pixels(targets), 1.2 * self.body_radius * scale, colour)
        self._disc(img, px, self.body_radius * scale, AGENT)
        return img

    def show(self, frame: NDArray[np.uint8], fps: int) -> None:
        """Blit a frame to a pygame window (``render_mode="human"``)."""
        try:
            import pygame
        except ImportError as err:  # pragma: no cover - depends on the extra
            raise ImportError("render_mode='human' needs pygame: pip install 'spin-bench[render]'") from err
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
