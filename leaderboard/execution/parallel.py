"""Running a sweep: reuse what is done and still valid, run the rest in isolated workers.

Every episode is a pure function of its :class:`~leaderboard.evaluation.evaluate.EpisodeSpec` and of
the policy that plays it, so the records do not depend on how many workers ran them or in
which order they finished. Only the main process writes ``results.jsonl`` (one atomic,
fsync'ed append per finished episode), so an interrupted sweep keeps every finished episode
and a rerun of the same command resumes with the rest.

A rerun reuses a stored record only if its key matches, its ``fingerprint`` is the policy's
current one (:func:`~leaderboard.sandbox.factories.policy_fingerprint`; for a third-party policy the
source hash its own process reports when it imports the module), and it passes
:func:`~leaderboard.evaluation.records.record_problem`. Records of another version of a policy,
invalid records and conflicting duplicates (the last one is used) are reported.

Backends: ``"process"`` runs episodes in a :class:`~leaderboard.execution.workers.WorkerPool` (any
number of workers, one included: the main process never runs an episode), where a hung
episode is stopped at ``episode_timeout`` and a dead worker fails only its own episode;
``"ray"`` runs them as Ray tasks on an existing cluster (``address``) or a local one (the
``ray`` extra). Third-party modules are imported only in processes of their own.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Any, Literal, cast

from leaderboard.evaluation.evaluate import EpisodeSpec, provenance, run_episode
from leaderboard.evaluation.records import record_problem
from leaderboard.execution.progress import EpisodeBar, compile_notice
from leaderboard.execution.workers import WorkerPool
from leaderboard.sandbox.confine import PolicyLimits, not_dumpable
from leaderboard.sandbox.factories import PolicyError, is_third_party, policy_fingerprint
from leaderboard.sandbox.host import Deadline, PolicyHost
from leaderboard.sandbox.landlock import FULL_ABI
from leaderboard.storage.store import EpisodeKey, ResultStore, differing_fields, episode_key

__all__ = ["DEFAULT_EPISODE_TIMEOUT", "Backend", "Failure", "SweepResult", "run_sweep", "spec_key"]

Backend = Literal["process", "ray"]
Outcome = tuple[Literal["ok", "error"], Any]
#: Seconds an episode may take by default: generous (the slowest default cell, MAPPO at
#: N = 100 with its centroid feature, takes under a minute on one core).
DEFAULT_EPISODE_TIMEOUT = 600.0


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
        outdated: Stored records of these specs made by another version of their policy.
        invalid: Stored records of these specs refused by :func:`record_problem` (run again).
        conflicts: Episodes with stored records that disagree (the last one was used).
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    reused: int = 0
    corrupt_lines: list[int] = field(default_factory=list)
    outdated: int = 0
    invalid: int = 0
    conflicts: int = 0


def spec_key(spec: EpisodeSpec) -> EpisodeKey:
    """The store key of the record a spec produces."""
    return episode_key(spec.key_fields())


def _safe_run(spec: EpisodeSpec, timeout: float | None = None, limits: PolicyLimits | None = None) -> Outcome:
    """Run one episode; report an exception as a message so that one bad cell spares the rest."""
    not_dumpable()  # a local worker is already; a Ray worker is made so here, before it holds an env
    try:
        record = run_episode(spec, timeout, limits)
    except Exception as err:  # any failure of a policy must not stop the sweep
        text = str(err)
        return "error", text if isinstance(err, PolicyError) else f"{type(err).__name__}: {text}"
    problem = record_problem(record, need_traces=True)
    return ("error", f"the episode produced an invalid record: {problem}") if problem else ("ok", record)


def _run_ray(
    specs: Sequence[EpisodeSpec], workers: int, address: str | None, timeout: float | None, limits: PolicyLimits
) -> Iterator[tuple[EpisodeSpec, Outcome]]:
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
        task: Any = ray.remote(num_cpus=1)(_safe_run)
        pending = {task.remote(spec, timeout, limits): spec for spec in specs}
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


def _warm_up(specs: Sequence[EpisodeSpec]) -> None:
    """Reset and step one env per scenario here, so that forked workers inherit compiled env kernels.

    Otherwise every worker compiles them on its first episode, at the same time, which
    counts against that episode's timeout.
    """
    for spec in {s.scenario: s for s in specs}.values():
        try:
            env = EpisodeSpec(spec.scenario, "-", spec.n_agents, steps=1, arena_size=spec.arena_size).make_env()
            env.reset(seed=0)
            env.step({a: [1.0, 0.0, 0.0, 0.0, 0.0] for a in env.possible_agents})
            env.close()
        except Exception:  # the episode itself will report what is wrong
            pass


def _compile_order(specs: Sequence[EpisodeSpec]) -> list[EpisodeSpec]:
    """``specs`` with the first episode of every (scenario, policy) first, then the rest, each in order.

    A worker's first episode of a policy compiles that policy's kernels (a scenario's own
    kernels with it). In the sweep's order the workers would all start on the same policy
    and compile the same kernels at once; first episodes of different policies on different
    workers compile them side by side, and the later episodes load them from numba's cache.
    """
    seen: set[tuple[str, str]] = set()
    first: list[EpisodeSpec] = []
    rest: list[EpisodeSpec] = []
    for spec in specs:
        cell = (spec.scenario, spec.policy)
        (rest if cell in seen else first).append(spec)
        seen.add(cell)
    return first + rest


class _Reuse:
    """The stored records of a sweep's specs, and which of them may be reused."""

    def __init__(self, store: ResultStore, need_traces: bool, report: Callable[[str], None]) -> None:
        numbered, bad_lines = store.load_numbered()
        self.path, self.need_traces, self.report = store.path, need_traces, report
        self.corrupt_lines = bad_lines
        if bad_lines:
            report(
                f"warning: {store.path}: lines {bad_lines} are corrupt and were not read; they are left in "
                "place, and any episode they held is run again"
            )
        self.stored: dict[EpisodeKey, list[tuple[int, dict[str, Any]]]] = {}
        for line, record in numbered:
            try:
                self.stored.setdefault(episode_key(record), []).append((line, record))
            except ValueError as err:
                report(f"warning: {store.path}: the record on line {line} has no valid key and was ignored ({err})")
        self.outdated: dict[str, int] = {}
        self.invalid: list[str] = []
        self.conflicts: list[str] = []

    def record_for(self, spec: EpisodeSpec, fingerprint: str) -> dict[str, Any] | None:
        """The stored record to reuse for ``spec``, or ``None`` (then it runs)."""
        current, valid = [], []
        for line, record in self.stored.get(spec_key(spec), []):
            if record.get("fingerprint") != fingerprint:
                self.outdated[spec.policy] = self.outdated.get(spec.policy, 0) + 1
            else:
                current.append((line, record))
        for line, record in current:
            problem = record_problem(record, self.need_traces)
            if problem:
                self.invalid.append(f"line {line} ({problem})")
            else:
                valid.append((line, record))
        if len(valid) > 1:
            last_line, last = valid[-1]
            differ = sorted({f for _, r in valid[:-1] for f in differing_fields(r, last)})
            if differ:
                lines = ", ".join(str(line) for line, _ in valid)
                self.conflicts.append(f"lines {lines} ({', '.join(differ[:4])} differ); line {last_line} is used")
        return valid[-1][1] if valid else None

    def notes(self) -> None:
        """Report what was not reused, once per kind."""
        for policy, count in self.outdated.items():
            self.report(
                f"note: {count} record(s) of policy {policy!r} in {self.path} were made by another version of it "
                "(their fingerprint differs) and are not reused"
            )
        if self.invalid:
            shown = "; ".join(self.invalid[:3]) + (
                f"; and {len(self.invalid) - 3} more" if len(self.invalid) > 3 else ""
            )
            self.report(f"warning: {self.path}: {len(self.invalid)} invalid record(s) are run again: {shown}")
        if self.conflicts:
            shown = "; ".join(self.conflicts[:3]) + (
                f"; and {len(self.conflicts) - 3} more" if len(self.conflicts) > 3 else ""
            )
            self.report(f"warning: {self.path}: {len(self.conflicts)} episode(s) have conflicting records: {shown}")


def _stale_note(reused: list[dict[str, Any]], path: Any, report: Callable[[str], None]) -> None:
    current = provenance()
    here = (current["git_revision"], current["version"])
    stale = sorted({str(r.get("git_revision")) for r in reused if (r.get("git_revision"), r.get("version")) != here})
    if stale:
        report(
            f"note: some of the {len(reused)} episodes reused from {path} were made by other evaluator code "
            f"(revision {', '.join(stale)}; now {current['git_revision']}); delete the file to recompute them"
        )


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
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT,
    need_traces: bool = False,
    policy_limits: PolicyLimits | None = None,
) -> SweepResult:
    """Run every spec that has no reusable record in ``store`` yet, appending records as they finish.

    Args:
        specs: The episodes of the sweep (duplicates are run once).
        store: The sweep's ``results.jsonl``.
        workers: Local worker processes (``process``), or CPUs of a local Ray instance (``ray``).
        backend: ``"process"`` or ``"ray"``.
        address: Address of an existing Ray cluster (``ray`` only; default: start a local one).
        progress: Show a tqdm bar (its remaining time once each worker has finished an
            episode), and say when the kernels compile before the first episode.
        desc: The bar's label.
        report: Where messages about corrupt lines, reuse and failures go.
        episode_timeout: Seconds an episode (and the import of a third-party module) may take;
            ``None``: no limit.
        need_traces: Reuse only records whose traces are complete (the diagnostics need them).
        policy_limits: The limits of every third-party policy's process (default: 4 GiB of memory).

    Returns:
        The records of ``specs`` (old and new) and the failures.
    """
    if backend not in ("process", "ray"):
        raise ValueError(f"backend={backend!r} is invalid: expected 'process' or 'ray'")
    if episode_timeout is not None and not episode_timeout > 0:
        raise ValueError(f"episode_timeout={episode_timeout!r} is invalid: expected a number of seconds > 0 or None")
    limits = policy_limits or PolicyLimits()
    unique = list(dict.fromkeys(specs))
    reuse = _Reuse(store, need_traces, report)
    result = SweepResult(corrupt_lines=reuse.corrupt_lines)
    chosen: dict[EpisodeKey, dict[str, Any]] = {}
    reused: list[dict[str, Any]] = []
    third_party = list(dict.fromkeys(s.policy for s in unique if is_third_party(s.policy)))
    probes: dict[str, PolicyHost] = {}
    warned: list[str] = []
    probe_deadline = Deadline.after(episode_timeout)
    todo: list[EpisodeSpec] = []

    def consider(spec: EpisodeSpec, fingerprint: str) -> None:
        record = reuse.record_for(spec, fingerprint)
        if record is None:
            todo.append(spec)
        else:
            chosen[spec_key(spec)] = record
            reused.append(record)
            result.reused += 1

    bar = EpisodeBar(len(unique), desc, enabled=progress, warm_up=max(workers, 1))

    def finish(spec: EpisodeSpec, outcome: Outcome) -> None:
        status, payload = outcome
        if status == "ok":
            store.append(payload)
            chosen[spec_key(spec)] = payload
        else:
            result.failures.append(Failure(spec, payload))
        bar.episode_done()

    def settle_probe(name: str) -> list[EpisodeSpec]:
        """Reuse or queue the specs of a probed policy; fail them all if its import failed."""
        host = probes.pop(name)
        mine = [s for s in unique if s.policy == name]
        try:
            fingerprint = host.handshake(probe_deadline)
            if host.missing and not warned:
                warned.append(name)
                report(
                    f"warning: third-party policies run under Landlock ABI {host.landlock_abi} (full isolation needs "
                    f"ABI {FULL_ABI}); not enforced here: {'; '.join(host.missing)}"
                )
        except PolicyError as err:
            for spec in mine:
                finish(spec, ("error", str(err)))
            return []
        finally:
            host.close()
        before = len(todo)
        for spec in mine:
            consider(spec, fingerprint)
        bar.skip(len(mine) - (len(todo) - before))
        return todo[before:]

    try:
        # Each module is imported first in a process of its own: a module that hangs, exits or
        # fails there fails its own cells only, and its fingerprint decides what can be reused.
        probes.update((name, PolicyHost(name, limits)) for name in third_party)
        for spec in unique:
            if not is_third_party(spec.policy):
                try:
                    fingerprint = policy_fingerprint(spec.policy, spec.scenario, dict(spec.policy_options))
                except PolicyError as err:  # a checkpoint that is no regular file: this cell only
                    finish(spec, ("error", str(err)))
                    continue
                consider(spec, fingerprint)
        bar.skip(result.reused)
        notice = compile_notice() if progress and (todo or probes) else None
        if notice:
            bar.above(report, notice)
        if backend == "ray":
            for name in list(probes):
                settle_probe(name)
            for spec, outcome in _run_ray(todo, workers, address, episode_timeout, limits):
                finish(spec, outcome)
        else:
            if todo or probes:
                _warm_up(unique)
            with WorkerPool(max(workers, 1), _safe_run, episode_timeout) as pool:
                for spec in _compile_order(todo):
                    pool.submit(spec, spec, episode_timeout, limits)
                while probes or pool.pending:
                    waits = [x for h in probes.values() for x in (h.conn, h.process.sentinel)] + pool.waitables()
                    waits_s = [pool.next_timeout(), probe_deadline.remaining() if probes else None]
                    finite = [t for t in waits_s if t is not None and math.isfinite(t)]
                    ready = set(wait(waits, timeout=max(min(finite), 0.0) + 0.01 if finite else None))
                    for name, host in list(probes.items()):
                        if host.conn in ready or host.process.sentinel in ready or probe_deadline.remaining() <= 0:
                            for spec in settle_probe(name):
                                pool.submit(spec, spec, episode_timeout, limits)
                    for key, done in pool.collect(ready):
                        finish(cast(EpisodeSpec, key), cast(Outcome, done))
    finally:
        for host in probes.values():
            host.kill()
        bar.close()
    reuse.notes()
    result.outdated, result.invalid, result.conflicts = (
        sum(reuse.outdated.values()),
        len(reuse.invalid),
        len(reuse.conflicts),
    )
    wanted = [spec_key(s) for s in unique]
    _stale_note(reused, store.path, report)
    result.records = [chosen[k] for k in wanted if k in chosen]
    grouped: dict[tuple[str, str], int] = {}
    for failure in result.failures:
        grouped[(failure.spec.policy, failure.message)] = grouped.get((failure.spec.policy, failure.message), 0) + 1
    for (policy, message), count in grouped.items():
        report(f"error: policy {policy!r} failed {count} episode(s): {message}")
    return result
