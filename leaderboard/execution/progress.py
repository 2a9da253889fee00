"""A sweep's progress: the episode bar, whose estimate waits for real episodes, and the compile notice.

The first episode of every worker compiles the policies' kernels, and the first sweep on a
machine compiles the world's too; a remaining time extrapolated from those episodes would be
far too long. The bar therefore shows the count and the elapsed time, and adds the rate and
the remaining time only from the episodes that finished after the first one of each worker.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import IO, Any

from tqdm import tqdm

from spin_envs.kernels.cache import step_kernels_cached

__all__ = ["COMPILE_NOTICE", "EpisodeBar", "compile_notice"]

#: Said before the first episode when the world's kernels are not in numba's cache.
COMPILE_NOTICE = (
    "compiling the world's and the policies' kernels (once: numba caches them for later runs); "
    "the first episodes wait for it, some seconds per policy"
)


def compile_notice() -> str | None:
    """:data:`COMPILE_NOTICE` when the world's kernels would compile on first use, else ``None``."""
    return COMPILE_NOTICE if step_kernels_cached() is False else None


class EpisodeBar:
    """A tqdm bar over a sweep's episodes that shows a remaining time only once episodes have run here.

    Args:
        total: Episodes of the sweep (reused ones included).
        desc: The bar's label.
        enabled: ``False``: nothing is drawn.
        warm_up: Episodes of this run whose time says nothing of the others' (one per worker:
            each compiles its kernels); the rate is measured from the last of them on.
        file: Where the bar is drawn (default: standard error).
        clock: Seconds, for tests (default: :func:`time.monotonic`).
    """

    def __init__(
        self,
        total: int,
        desc: str,
        *,
        enabled: bool,
        warm_up: int,
        file: IO[str] | None = None,
        clock: Any = time.monotonic,
    ) -> None:
        if warm_up < 1:
            raise ValueError(f"warm_up={warm_up!r} is invalid: expected an integer >= 1")
        self.warm_up, self.clock = warm_up, clock
        self.finished = 0
        self._since: tuple[float, int] | None = None  # (time, finished) when the warm-up ended
        self.bar: Any = tqdm(
            total=total,
            desc=desc,
            unit="ep",
            disable=not enabled,
            dynamic_ncols=True,
            leave=False,
            file=file,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]",
        )

    def skip(self, n: int) -> None:
        """Count ``n`` episodes that did not run here (reused records, a policy that failed to import)."""
        self.bar.update(n)

    def episode_done(self) -> None:
        """Count one episode that ran here, and from the second after the warm-up on, the remaining time."""
        self.finished += 1
        now = self.clock()
        if self.finished == self.warm_up:
            self._since = (now, self.finished)
        elif self._since is not None and now > self._since[0]:
            rate = (self.finished - self._since[1]) / (now - self._since[0])
            left = max(self.bar.total - self.bar.n - 1, 0) / rate
            self.bar.set_postfix_str(f"{tqdm.format_interval(left)} left, {rate:.2f} ep/s", refresh=False)
        self.bar.update(1)

    def above(self, report: Callable[[str], None], text: str) -> None:
        """Say ``text`` through ``report`` on a line of its own, the bar redrawn below it."""
        self.bar.clear()
        report(text)
        self.bar.refresh()

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()
