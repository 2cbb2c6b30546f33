"""Dataset generation (the paper's Algorithm 2): many simulated talks -> a labelled dataset.

``generate_dataset(3000, persona="talkative")`` runs 3000 simulations of 12 rounds (36,000
samples, the paper's dataset). Each simulation draws the robot's gaze strategy at random
(human, stare, random) and chooses actions with a policy: uniformly random by default (the
paper's exploration policy for base datasets), or any decision module.

Determinism: every simulation is seeded from ``(seed, sim_id)`` only (user, policy and gaze
strategy), and rows are written in simulation order, so the output is byte-identical whatever
the number of workers.

Robust output: simulations run in chunks of :data:`CHUNK_SIMS` on a process pool (both cores by
default). Each finished chunk is written atomically to ``<out>.parts/`` next to the output, with
a manifest of the arguments. An interrupted run re-run with the same arguments continues with
the missing chunks (no row is lost or duplicated); when all chunks exist the output is written
atomically and the parts folder removed.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import contextlib
import hashlib
import json
import os
import random
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from framework.core.errors import ConfigError
from framework.core.events import GAZE_STRATEGIES
from framework.core.locks import file_lock
from framework.core.reporter import SILENT, Reporter
from framework.core.workers import process_pool, stop_pool
from framework.decision.module import DECISION_MODULES, Decision, DecisionContext, DecisionModule, decide_now
from framework.interaction.features import N_FEATURES
from framework.learning.dataset import FLOAT_FORMAT, Dataset, atomic_write_text, format_rows, read_dataset
from simulator.batch.talk import Policy, simulate_talk
from simulator.behaviour.persona import load_persona
from simulator.expert_system.engine import engine_for, persona_rules
from simulator.user.persona_user import create_user
from simulator.user.simulated_user import SimulatedUser

#: Simulations per chunk (fixed, so resuming does not depend on the number of workers).
CHUNK_SIMS = 25
ROUNDS = 12
MANIFEST_VERSION = 1


def derive_seed(*parts: object) -> int:
    """A 63-bit seed from any parts (stable across runs, platforms and processes)."""
    h = hashlib.sha256("|".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:8], "big") >> 1


class RandomPolicy:
    """Uniformly random adaptive actions (the paper's exploration policy), seeded."""

    def __init__(self, seed: int) -> None:
        self._rng = random.Random(seed)

    def __call__(self, ctx: DecisionContext) -> Decision:
        return Decision(action=self._rng.choice(list(ctx.candidates)), reason="random policy")


@dataclass(frozen=True)
class ModulePolicyFactory:
    """Builds a registered decision module per simulation (picklable, for worker processes)."""

    name: str
    options: dict[str, Any] = field(default_factory=dict)
    #: What the run provides to modules that declare it (e.g. a default-model provider).
    provided: dict[str, Any] = field(default_factory=dict, repr=False)

    def __call__(self, seed: int) -> Policy:
        module: DecisionModule = DECISION_MODULES.build(
            self.name, self.options, provided={**self.provided, "seed": seed}
        )
        decide_now_setup(module)
        return lambda ctx: decide_now(module, ctx)


def decide_now_setup(module: DecisionModule) -> None:
    """Run a module's async ``setup`` hook from synchronous code."""
    coro = module.setup()
    try:
        coro.send(None)
    except StopIteration:
        return
    coro.close()
    loop = asyncio.new_event_loop()
    try:
        loop.run_until_complete(module.setup())
    finally:
        loop.close()


PolicyFactory = Callable[[int], Policy]


def _policy_for(factory: PolicyFactory | str | None, seed: int) -> Policy:
    if factory is None or factory == "random":
        return RandomPolicy(seed)
    if isinstance(factory, str):
        return ModulePolicyFactory(factory)(seed)
    return factory(seed)


@dataclass(frozen=True)
class _Job:
    persona: str
    individual: int | None
    seed: int
    first: int
    count: int
    policy: PolicyFactory | str | None
    rules: str | None


def _fmt_float(v: float) -> float:
    return float(FLOAT_FORMAT.format(v))


def _rss_kb() -> int:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:  # pragma: no cover - not Linux
        pass
    import resource  # optional: POSIX only (the fallback where /proc is missing)

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _simulate_chunk_probed(job: _Job) -> tuple[Dataset, int, int]:
    """:func:`simulate_chunk` plus the worker's pid and resident memory after it (memory probe)."""
    ds = simulate_chunk(job)
    return ds, os.getpid(), _rss_kb()


def simulate_chunk(job: _Job) -> Dataset:
    """Run simulations ``first .. first+count-1``; rows rounded exactly as the CSV stores them."""
    rows: list[list[float]] = []
    labels: list[str] = []
    meta: dict[str, list[Any]] = {"sim_id": [], "round": [], "persona": [], "individual": [], "seed": []}
    persona_name = load_persona(job.persona).name
    for sim in range(job.first, job.first + job.count):
        user_seed = derive_seed("user", job.seed, sim)
        user = create_user(job.persona, job.individual, user_seed, rules=job.rules)
        strategy = random.Random(derive_seed("strategy", job.seed, sim)).choice(GAZE_STRATEGIES)
        policy = _policy_for(job.policy, derive_seed("policy", job.seed, sim))
        for s in simulate_talk(user, policy, rounds=ROUNDS, gaze_strategy=strategy, talk=0):
            rows.append([_fmt_float(v) for v in s.features])
            labels.append(s.label)
            meta["sim_id"].append(sim)
            meta["round"].append(s.round)
            meta["persona"].append(persona_name)
            meta["individual"].append("" if job.individual is None else str(job.individual))
            meta["seed"].append(job.seed)
    X = np.asarray(rows, dtype=np.float64).reshape(-1, N_FEATURES)
    return Dataset(X, np.asarray(labels, dtype=object), {k: np.asarray(v) for k, v in meta.items()})


def _chunks(n_sims: int) -> Iterator[tuple[int, int]]:
    for first in range(0, n_sims, CHUNK_SIMS):
        yield first, min(CHUNK_SIMS, n_sims - first)


def _policy_key(policy: object) -> str:
    if policy is None or isinstance(policy, str):
        return str(policy or "random")
    if isinstance(policy, ModulePolicyFactory):
        return repr(policy)
    name = getattr(policy, "__qualname__", type(policy).__qualname__)
    return f"{getattr(policy, '__module__', '?')}.{name}"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _manifest(
    n_sims: int,
    persona: str,
    seed: int,
    individual: int | None,
    policy: object,
    rules: str | None,
    persona_file: str,
) -> dict[str, Any]:
    """The arguments of a run, and digests of the persona and rule files it uses."""
    rules_file = Path(rules) if rules is not None else persona_rules(load_persona(persona))
    return {
        "version": MANIFEST_VERSION,
        "n_sims": n_sims,
        "persona": persona,
        "seed": seed,
        "individual": individual,
        "policy": _policy_key(policy),
        "rules": rules,
        "chunk_sims": CHUNK_SIMS,
        "rounds": ROUNDS,
        "persona_sha": _digest(Path(persona_file)),
        "rules_sha": _digest(rules_file),
    }


@contextlib.contextmanager
def _lock_output(out: Path | None) -> Iterator[None]:
    """An exclusive lock on ``out`` (a lock file next to it): two runs never write one output. It
    dies with its holder (and the holder's workers die with it), so a killed run never blocks
    the resume."""
    if out is None:
        yield
        return
    with file_lock(out.with_name(f".{out.name}.lock"), wait=False) as locked:
        if not locked:
            raise ConfigError(f"another 'hri generate' is writing {out} right now")
        yield


def parts_dir(out: Path) -> Path:
    """Where the chunks of an unfinished run of ``out`` are kept."""
    return out.with_name(out.name + ".parts")


class UnfinishedRunError(ConfigError):
    """The output's ``.parts`` folder holds an unfinished run with other arguments."""


def generate_dataset(
    n_sims: int,
    *,
    persona: str = "talkative",
    seed: int = 0,
    policy_factory: PolicyFactory | str | None = None,
    workers: int | None = None,
    out: Path | str | None = None,
    reporter: Reporter = SILENT,
    individual: int | None = None,
    rules: str | Path | None = None,
    fresh: bool = False,
    max_chunks: int | None = None,
    stats: dict[str, Any] | None = None,
) -> Dataset:
    """Run ``n_sims`` simulated talks of 12 rounds and return (and optionally write) the dataset.

    ``policy_factory(sim_seed) -> policy`` builds the action policy of one simulation (default:
    uniformly random); a string names a registered decision module. ``workers`` defaults to all
    cores. With ``out`` the CSV is written atomically; an interrupted run resumes from
    ``<out>.parts`` when re-run with the same arguments (``fresh=True`` discards it).
    ``max_chunks`` stops after that many new chunks (to test interruption). ``stats``, if given,
    receives ``resumed_sims`` (simulations taken from an earlier, interrupted run) and
    ``worker_rss_kb``: per worker process, its resident memory after each chunk, in completion
    order (a memory probe: it must stay flat over a long run). Two runs never write the same
    output at once (a lock file next to it).
    """
    if n_sims < 1:
        raise ConfigError("the number of simulations must be at least 1")
    persona_obj = load_persona(persona)  # validates the persona early (ConfigError / ValidationError)
    if rules is None:
        engine_for(persona_rules(persona_obj))  # validates the rule file early
        rules_s = None
    else:
        engine_for(rules)
        rules_s = str(Path(rules).resolve())
    workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    chunks = list(_chunks(n_sims))
    done: dict[int, Dataset] = {}
    out_p = Path(out) if out is not None else None
    pdir = parts_dir(out_p) if out_p is not None else None
    with _lock_output(out_p):
        manifest = _manifest(n_sims, persona, seed, individual, policy_factory, rules_s, persona_obj.file)
        if pdir is not None:
            if fresh and pdir.exists():
                shutil.rmtree(pdir)
            mpath = pdir / "manifest.json"
            if pdir.exists():
                try:
                    old = json.loads(mpath.read_text())
                except (OSError, ValueError):
                    old = None
                if old != manifest:
                    raise UnfinishedRunError(
                        f"{pdir} holds an unfinished run with other arguments ({old}); "
                        "re-run "
                        "with the same arguments to resume it, or start afresh to discard it"
                    )
                for i, (first, _) in enumerate(chunks):
                    cp = pdir / f"chunk_{first:07d}.csv"
                    if cp.exists():
                        done[i] = read_dataset(cp)
            else:
                pdir.mkdir(parents=True)
                atomic_write_text(mpath, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        todo = [i for i in range(len(chunks)) if i not in done]
        if stats is not None:
            stats["resumed_sims"] = sum(chunks[i][1] for i in done)
        if max_chunks is not None:
            todo = todo[:max_chunks]
        jobs = {
            i: _Job(persona, individual, seed, chunks[i][0], chunks[i][1], policy_factory, rules_s)
            for i in todo
        }

        def finished(i: int, ds: Dataset) -> None:
            done[i] = ds
            if pdir is not None:
                atomic_write_text(pdir / f"chunk_{chunks[i][0]:07d}.csv", format_rows(ds))

        rss: dict[int, list[int]] = {}
        if stats is not None:
            stats["worker_rss_kb"] = rss
        with reporter.task(
            "simulations", total=n_sims, completed=sum(chunks[i][1] for i in done)
        ) as progress:
            advance = progress.advance
            if workers == 1 or len(todo) <= 1:
                for i in todo:
                    ds, pid, kb = _simulate_chunk_probed(jobs[i])
                    rss.setdefault(pid, []).append(kb)
                    finished(i, ds)
                    advance(chunks[i][1])
            else:
                with process_pool(min(workers, len(todo))) as pool:
                    futures = {pool.submit(_simulate_chunk_probed, jobs[i]): i for i in todo}
                    try:
                        for fut in cf.as_completed(futures):
                            i = futures[fut]
                            ds, pid, kb = fut.result()
                            rss.setdefault(pid, []).append(kb)
                            finished(i, ds)
                            advance(chunks[i][1])
                    except BaseException:  # interrupted (or a chunk failed): stop the workers now
                        stop_pool(pool)
                        raise
        if len(done) < len(chunks):  # stopped early (max_chunks): the chunks so far, in order
            return Dataset.concat(done[i] for i in sorted(done))
        ds = Dataset.concat(done[i] for i in range(len(chunks)))
        if out_p is not None:
            atomic_write_text(out_p, format_rows(ds))
            if pdir is not None:
                shutil.rmtree(pdir, ignore_errors=True)
        return ds


@dataclass
class SimulationTrace:
    """One re-run simulation of a dataset, with the generator's latent truth per round."""

    user: Any
    strategy: str
    samples: list[Any]
    truths: list[Any]


def replay_simulation(
    sim: int,
    *,
    persona: str = "talkative",
    seed: int = 0,
    individual: int | None = None,
    policy_factory: PolicyFactory | str | None = None,
    rules: str | Path | None = None,
) -> SimulationTrace:
    """Re-run simulation ``sim`` of ``generate_dataset(..., seed=seed)`` exactly (for explanations)."""
    user = create_user(persona, individual, derive_seed("user", seed, sim), rules=rules)
    strategy = random.Random(derive_seed("strategy", seed, sim)).choice(GAZE_STRATEGIES)
    policy = _policy_for(policy_factory, derive_seed("policy", seed, sim))
    truths: list[Any] = []

    class _Recorder(SimulatedUser):
        persona = user.persona
        individual = user.individual

        def start_talk(self, talk: int, gaze_strategy: str) -> None:
            user.start_talk(talk, gaze_strategy)

        def answer(self, prompt: str, robot: Any, action: str | None) -> Any:
            events = user.answer(prompt, robot, action)
            truths.append(user.last_truth)
            return events

        def judge(self, before: Any, robot_before: Any, action: str, after: Any) -> str:
            return user.judge(before, robot_before, action, after)

    samples = simulate_talk(_Recorder(), policy, rounds=ROUNDS, gaze_strategy=strategy, talk=0)
    return SimulationTrace(user=user, strategy=strategy, samples=samples, truths=truths)
