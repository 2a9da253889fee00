"""Running a sweep: skip what is done, run the rest in parallel, append each record as it lands.

Every episode is a pure function of its :class:`~leaderboard.evaluate.EpisodeSpec`, so the
records do not depend on how many workers ran them or in which order they finished. Only
the main process writes ``results.jsonl`` (one atomic, fsync'ed append per finished
episode), so an interrupted sweep keeps every finished episode and a rerun of the same
command resumes with the rest.

Backends: ``workers == 1`` runs in-process; ``"process"`` a
``concurrent.futures.ProcessPoolExecutor``; ``"ray"`` Ray tasks on an existing cluster
(``address``) or on a local one started for the sweep (the ``ray`` extra).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Literal

from tqdm import tqdm

from leaderboard.evaluate import EpisodeSpec, provenance, run_episode
from leaderboard.factories import PolicyError, is_third_party, load_factory
from leaderboard.store import EpisodeKey, ResultStore, episode_key

__all__ = ["Backend", "Failure", "SweepResult", "run_sweep", "spec_key"]

Backend = Literal["process", "ray"]
Outcome = tuple[Literal["ok", "error"], Any]


@dataclass(frozen=True)
class Failure:
    """An episode that did not produce a record (it is rerun next time)."""

    spec: EpisodeSpec
    message: str


@dataclass
class SweepResult:
    """What a sweep produced.

    Attributes:
        records: One record per spec that has one, in the order of the specs.
        failures: The specs that failed, with why.
        reused: How many records came from an earlier run of the same sweep.
        corrupt_lines: Line numbers of ``results.jsonl`` that could not be read.
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    reused: int = 0
    corrupt_lines: list[int] = field(default_factory=list)


def spec_key(spec: EpisodeSpec) -> EpisodeKey:
    """The store key of the record a spec produces."""
    return episode_key(spec.key_fields())


def _safe_run(spec: EpisodeSpec) -> Outcome:
    """Run one episode; report an exception as a message so that one bad cell spares the rest."""
    try:
        return "ok", run_episode(spec)
    except Exception as err:  # any failure of a policy must not stop the sweep
        text = str(err)
        return "error", text if isinstance(err, PolicyError) else f"{type(err).__name__}: {text}"


def _init_worker() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _mp_context() -> multiprocessing.context.BaseContext:
    # fork starts a worker in milliseconds and inherits imported third-party modules; where
    # it is unavailable (or unsafe, on macOS) spawn gets sys.path passed on instead.
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return multiprocessing.get_context(method)


def _run_local(specs: Sequence[EpisodeSpec], workers: int) -> Iterator[tuple[EpisodeSpec, Outcome]]:
    if workers <= 1:
        for spec in specs:
            yield spec, _safe_run(spec)
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(), initializer=_init_worker) as pool:
        futures = {pool.submit(_safe_run, spec): spec for spec in specs}
        try:
            for future in as_completed(futures):
                try:
                    outcome = future.result()
                except BrokenProcessPool as err:
                    outcome = ("error", f"worker process died: {err}")
                yield futures[future], outcome
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _run_ray(specs: Sequence[EpisodeSpec], workers: int, address: str | None) -> Iterator[tuple[EpisodeSpec, Outcome]]:
    if not specs:  # nothing left to run: do not start (or join) a cluster
        return
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("--backend ray needs Ray: pip install 'spin-bench[ray]'") from err
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_safe_run)
        pending = {task.remote(spec): spec for spec in specs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                spec = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as err:  # a task lost with its node, for instance
                    outcome = ("error", f"ray task failed: {type(err).__name__}: {err}")
                yield spec, outcome
    finally:
        if started:
            ray.shutdown()


def _third_party_errors(specs: Sequence[EpisodeSpec]) -> dict[str, str]:
    """Import every third-party factory once; a policy that cannot be imported fails all its cells."""
    errors = {}
    for name in dict.fromkeys(s.policy for s in specs if is_third_party(s.policy)):
        try:
            load_factory(name)
        except PolicyError as err:
            errors[name] = str(err)
    return errors


def run_sweep(
    specs: Sequence[EpisodeSpec],
    store: ResultStore,
    *,
    workers: int = 1,
    backend: Backend = "process",
    address: str | None = None,
    progress: bool = True,
    desc: str = "episodes",
    report: Callable[[str], None] = lambda text: print(text, file=sys.stderr),
) -> SweepResult:
    """Run every spec that has no record in ``store`` yet, appending records as they finish.

    Args:
        specs: The episodes of the sweep (duplicates are run once).
        store: The sweep's ``results.jsonl``.
        workers: Local processes (``process``), or CPUs of a local Ray instance (``ray``).
        backend: ``"process"`` or ``"ray"``.
        address: Address of an existing Ray cluster (``ray`` only; default: start a local one).
        progress: Show a tqdm bar.
        desc: The bar's label.
        report: Where messages about corrupt lines and failures go.

    Returns:
        The records of ``specs`` (old and new) and the failures.
    """
    if backend not in ("process", "ray"):
        raise ValueError(f"backend={backend!r} is invalid: expected 'process' or 'ray'")
    unique = list(dict.fromkeys(specs))
    result = SweepResult()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # reported below, with what happens to those lines
        loaded = store.load(strict=False)
    result.corrupt_lines = loaded.bad_lines
    if loaded.bad_lines:
        report(
            f"warning: {store.path}: lines {loaded.bad_lines} are corrupt and were not read; they are left in "
            "place, and any episode they held is run again"
        )
    by_key: dict[EpisodeKey, dict[str, Any]] = {}
    for record in loaded.records:
        try:
            by_key.setdefault(episode_key(record), record)
        except ValueError as err:
            report(f"warning: {store.path}: a record without a valid key was ignored ({err})")
    wanted = {spec_key(s): s for s in unique}
    result.reused = sum(1 for k in wanted if k in by_key)
    current = provenance()
    here = (current["git_revision"], current["version"])
    reused = [by_key[k] for k in wanted if k in by_key]
    stale = sorted({str(r.get("git_revision")) for r in reused if (r.get("git_revision"), r.get("version")) != here})
    if stale:
        report(
            f"note: some of the {result.reused} episodes reused from {store.path} were made by other code "
            f"(revision {', '.join(stale)}; now {current['git_revision']}); delete the file to recompute them"
        )
    todo = [s for s in unique if spec_key(s) not in by_key]
    broken = _third_party_errors(todo)
    runnable = [s for s in todo if s.policy not in broken]
    for spec in todo:
        if spec.policy in broken:
            result.failures.append(Failure(spec, broken[spec.policy]))
    bar = tqdm(
        total=len(unique),
        initial=result.reused,
        desc=desc,
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
        leave=False,
    )
    try:
        runner = _run_ray(runnable, workers, address) if backend == "ray" else _run_local(runnable, workers)
        for spec, (status, payload) in runner:
            if status == "ok":
                store.append(payload)
                by_key[spec_key(spec)] = payload
            else:
                result.failures.append(Failure(spec, payload))
            bar.update(1)
    finally:
        bar.close()
    result.records = [by_key[k] for k in wanted if k in by_key]
    seen: set[tuple[str, str]] = set()
    for failure in result.failures:
        if (failure.spec.policy, failure.message) not in seen:
            seen.add((failure.spec.policy, failure.message))
            count = sum(
                1 for f in result.failures if f.spec.policy == failure.spec.policy and f.message == failure.message
            )
            report(f"error: policy {failure.spec.policy!r} failed {count} episode(s): {failure.message}")
    return result
