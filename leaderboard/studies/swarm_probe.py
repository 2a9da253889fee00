"""The probe of a ``scaling --preset swarm`` cell (:mod:`leaderboard.studies.swarm`): can it run, and what does a step cost?

A probe runs in a fresh process of its own (forked where the platform allows), under an
address-space limit of ``memory_limit_gib`` above what the process has mapped: it builds the
cell's env and controller, takes one untimed step (imports, compilation, caches) and times
``PROBE_STEPS`` more (CPU and wall). On Linux it reads the process's resident memory
(``/proc/self/status``): ``held_memory_bytes`` after the first step above the process before
the env was built, ``step_memory_bytes`` the peak of the timed steps above that (``VmHWM``,
reset through ``/proc/self/clear_refs``). A cell is skipped, with the reason, when its probe
runs out of memory, takes more than ``step_limit`` CPU seconds per step, does not finish in
time, or cannot build its controller; MAPPO is left out only where no checkpoint is installed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

from leaderboard.evaluation.evaluate import EpisodeSpec
from leaderboard.methods import method_entry
from leaderboard.sandbox.factories import build_policy, is_third_party, policy_fingerprint
from leaderboard.sandbox.host import die_with_parent, mp_context
from leaderboard.storage.store import ResultStore

__all__ = ["PROBE_STEPS", "Cell", "Limits", "Probes"]

#: Timed controller steps of a probe, after one untimed one.
PROBE_STEPS = 2
#: Wall seconds a probe may take beyond its steps' limit (env, policy and compilation).
PROBE_SETUP_S = 180.0


@dataclass(frozen=True)
class Cell:
    """One method in one scenario at one swarm size."""

    scenario: str
    policy: str
    coupling: str | None
    variant: str | None
    policy_options: tuple[tuple[str, Any], ...]
    n_agents: int
    arena_size: float
    seeds: tuple[int, ...]
    steps: int

    def spec(self, seed: int, steps: int | None = None) -> EpisodeSpec:
        """The episode of ``seed`` (``steps``: another horizon, for the probe)."""
        return EpisodeSpec(
            self.scenario, self.policy, self.n_agents, int(seed), int(steps or self.steps),
            coupling=self.coupling, variant=self.variant, policy_options=self.policy_options,
            arena_size=self.arena_size,
        )  # fmt: skip

    def key(self) -> dict[str, Any]:
        """What identifies the cell (and its probe) in ``probes.jsonl``."""
        return {
            "scenario": self.scenario, "policy": self.policy, "coupling": self.coupling, "variant": self.variant,
            "n_agents": self.n_agents, "arena_size": self.arena_size,
        }  # fmt: skip


@dataclass(frozen=True)
class Limits:
    """What a probe allows.

    Attributes:
        step_limit: CPU seconds a controller step may take.
        memory_limit_gib: GiB a probe may add to its process.
        policies_explicit: Whether the user named the policies (then MAPPO is probed everywhere).
    """

    step_limit: float
    memory_limit_gib: float
    policies_explicit: bool = False

    def fields(self) -> dict[str, Any]:
        """The limits as they are recorded with each probe."""
        return {"step_limit": self.step_limit, "memory_limit_gib": self.memory_limit_gib, "probe_steps": PROBE_STEPS}


def _proc_status() -> dict[str, int]:
    """``VmSize``, ``VmRSS`` and ``VmHWM`` of this process in bytes (Linux; empty elsewhere)."""
    try:
        lines = Path("/proc/self/status").read_text().splitlines()
    except OSError:
        return {}
    out = {}
    for line in lines:
        name, _, value = line.partition(":")
        if name in ("VmSize", "VmRSS", "VmHWM"):
            out[name] = int(value.split()[0]) * 1024
    return out


def _limit_memory(extra_bytes: int) -> None:
    """Let this process map at most ``extra_bytes`` more than it has mapped now (where supported)."""
    try:
        import resource

        size = _proc_status().get("VmSize")
        if size is not None:
            _, hard = resource.getrlimit(resource.RLIMIT_AS)
            resource.setrlimit(resource.RLIMIT_AS, (size + extra_bytes, hard))
    except (ImportError, ValueError, OSError):
        pass


def _reset_peak() -> None:
    """Start the peak resident size (``VmHWM``) afresh from the current one (Linux; else nothing)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _probe_steps(cell: Cell, memory_limit_gib: float) -> dict[str, Any]:
    """In the probe's process: build the cell and time its controller; the measurements.

    ``held_memory_bytes``: resident memory after the first step above the process before the
    env was built (the env, the controller's state, and what its first step imported and
    compiled); ``step_memory_bytes``: the peak during the timed steps above that.
    """
    _reset_peak()
    before = _proc_status()
    _limit_memory(int(memory_limit_gib * 2**30))
    spec = cell.spec(cell.seeds[0], PROBE_STEPS + 2)
    env = spec.make_env()
    policy = build_policy(spec.policy, env, dict(spec.policy_options))
    obs, _ = env.reset(seed=spec.seed)
    policy.reset(spec.seed)
    obs, *_ = env.step(policy.act(obs))  # the first step compiles and fills caches
    _reset_peak()
    held = _proc_status()
    cpu, wall = [], []
    for _ in range(PROBE_STEPS):
        c0, w0 = time.process_time(), time.perf_counter()
        actions = policy.act(obs)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        obs, *_ = env.step(actions)
    after = _proc_status()
    measured = bool(before and held and after)
    return {
        "step_cpu_s": sum(cpu) / len(cpu),
        "step_wall_s": sum(wall) / len(wall),
        "held_memory_bytes": held["VmRSS"] - before["VmRSS"] if measured else None,
        "step_memory_bytes": max(after["VmHWM"] - held["VmRSS"], 0) if measured else None,
    }


def _probe_child(conn: Any, cell: Cell, memory_limit_gib: float, parent: int) -> None:
    die_with_parent(parent)
    try:
        conn.send(("ok", _probe_steps(cell, memory_limit_gib)))
    except BaseException as err:  # every failure is a reason for the table
        memory = _memory_error(err)
        if memory is not None:
            text = str(memory).splitlines()[0] if str(memory) else ""
            # torch's message starts with the allocator's source line: keep what it tried to allocate
            conn.send(("memory", text[text.find("you tried") :] if "you tried" in text else text or None))
        else:
            conn.send(("error", f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"))
    finally:
        conn.close()


#: How allocators that raise something other than ``MemoryError`` say they ran out (torch's CPU
#: allocator raises a ``RuntimeError``).
_OUT_OF_MEMORY = ("can't allocate memory", "Cannot allocate memory")


def _memory_error(err: BaseException | None) -> BaseException | None:
    """The out-of-memory error behind ``err`` (itself, or what it was raised from), if any."""
    seen = 0
    while err is not None and seen < 10:
        if isinstance(err, MemoryError) or any(text in str(err) for text in _OUT_OF_MEMORY):
            return err
        err, seen = err.__cause__ or err.__context__, seen + 1
    return None


def _verdict(cell: Cell, limits: Limits, status: str, payload: Any, timeout: float) -> dict[str, Any]:
    """The probe record of a cell: measurements and ``skipped`` (``None`` or the reason)."""
    record: dict[str, Any] = {**cell.key(), "skipped": None}
    if status == "ok":
        record.update(payload)
        if payload["step_cpu_s"] > limits.step_limit:
            record["skipped"] = (
                f"a controller step takes {payload['step_cpu_s']:.1f} s CPU, over the {limits.step_limit:g} s limit"
            )
    elif status == "memory":
        record["skipped"] = f"needs more than the {limits.memory_limit_gib:g} GiB memory limit" + (
            f" ({payload})" if payload else ""
        )
    elif status == "timeout":
        record["skipped"] = f"the probe did not finish {PROBE_STEPS + 1} steps in {timeout:.0f} s"
    else:
        record["skipped"] = f"cannot run: {payload}"
    return record


def _left_out(cell: Cell, limits: Limits) -> str | None:
    """Why a default policy is left out of a cell without probing it (a learned method's checkpoints)."""
    if method_entry(cell.policy).needs_checkpoint and not limits.policies_explicit and not cell.policy_options:
        return method_entry(cell.policy).missing_checkpoint(cell.scenario)
    return None


class Probes:
    """The probe record of every cell, and the file ``probes.jsonl`` that keeps them for a rerun."""

    def __init__(self, path: Path, limits: Limits) -> None:
        self.store, self.limits = ResultStore(path), limits
        self.records: dict[tuple[Any, ...], dict[str, Any]] = {}
        self._stored = {_probe_key(r): r for r in self.store.load(strict=False).records}

    def key(self, cell: Cell) -> tuple[Any, ...]:
        """A cell's probe key: the cell, the limits, and the policy's fingerprint."""
        fingerprint = policy_fingerprint(cell.policy, cell.scenario, dict(cell.policy_options))
        return _probe_key({**cell.key(), **self.limits.fields(), "fingerprint": fingerprint})

    def __getitem__(self, cell: Cell) -> dict[str, Any]:
        return self.records[self.key(cell)]

    def run(self, cells: Sequence[Cell], workers: int = 1, report: Any = print) -> None:
        """Probe every cell without a stored probe, ``workers`` at a time; record each."""
        todo = []
        for cell in cells:
            key, reason = self.key(cell), _left_out(cell, self.limits)
            if reason is not None:
                self.records[key] = {**cell.key(), "skipped": f"left out: {reason}"}
            elif key in self._stored and not is_third_party(cell.policy):
                self.records[key] = self._stored[key]
            else:
                todo.append(cell)
        timeout = PROBE_SETUP_S + self.limits.step_limit * (PROBE_STEPS + 1) * 4  # wall time on a loaded machine
        ctx = mp_context()
        running: dict[Any, tuple[Any, Cell, float]] = {}
        while todo or running:
            while todo and len(running) < max(workers, 1):
                cell = todo.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                args = (child, cell, self.limits.memory_limit_gib, os.getpid())
                proc = ctx.Process(target=_probe_child, args=args, daemon=True)
                proc.start()
                child.close()
                running[parent] = (proc, cell, time.monotonic() + timeout)
            ready = wait(list(running), timeout=1.0)
            for conn, (proc, cell, deadline) in list(running.items()):
                if conn in ready:
                    try:
                        status, payload = conn.recv()
                    except EOFError:  # killed, e.g. by the OOM killer
                        status, payload = "memory" if proc.exitcode == -9 else "error", f"exit code {proc.exitcode}"
                elif time.monotonic() > deadline:
                    proc.kill()
                    status, payload = "timeout", None
                else:
                    continue
                proc.join(5)
                conn.close()
                del running[conn]
                fingerprint = policy_fingerprint(cell.policy, cell.scenario, dict(cell.policy_options))
                record = {**_verdict(cell, self.limits, status, payload, timeout), **self.limits.fields()}
                record["fingerprint"] = fingerprint
                self.store.append(record)
                self.records[self.key(cell)] = record
                done = record["skipped"] or f"{record['step_cpu_s'] * 1e3:.1f} ms CPU per step"
                report(f"probe {cell.scenario} {cell.policy} N={cell.n_agents}: {done}")


def _probe_key(record: dict[str, Any]) -> tuple[Any, ...]:
    names: tuple[str, ...] = ("scenario", "policy", "coupling", "variant", "n_agents", "arena_size")
    names += ("step_limit", "memory_limit_gib", "probe_steps", "fingerprint")
    return tuple(record.get(n) for n in names)
