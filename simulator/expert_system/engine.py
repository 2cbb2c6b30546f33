"""The expert-system engine: one sample in, one label out, with a trace of the rules that fired.

Evaluation of a sample:

1. assert the base facts (``sample``, ``emotion``, ``emotion_before``, ``gaze``; see
   :mod:`simulator.expert_system.facts`) in one durable_rules session;
2. for each priority level in order, assert that level's stage marker: the rules of the level
   fire (their actions emit derived facts or record a label);
3. stop at the first level that produced a label (the first label rule of that level in file
   order wins); delete the session.

durable_rules' traps (SPEC section 5) are handled here:

* at most 1024 live sessions per ruleset: every sample uses the same session id, and the
  session is deleted after the sample, also after errors, so memory stays bounded;
* ``delete_state`` on a session in which no rule action ran crashes durable_rules 2.0.28
  (segfault / abort): such a session first runs a hidden no-op closing rule;
* one registration per ruleset name per Host: each engine has its own private ``Host``
  (with durable's background dispatch timers disabled: everything runs synchronously);
* exceptions inside rule actions are swallowed by durable_rules' Python layer: the engine
  drives durable's core directly, so an action's exception propagates; the action is
  abandoned and a :class:`~framework.core.errors.RuleError` names the rule and its line;
* durable_rules' C core keeps global state and the engine reuses one session id: evaluations
  from several threads (e.g. Dask workers with ``threads_per_worker > 1``) corrupt each other
  (``Could not delete state, error code: 309``, ``Invalid rule context``, segfaults). Every
  evaluation therefore holds one process-wide lock (:data:`DURABLE_LOCK`), so any number of
  threads may judge at once; they take turns inside durable_rules;
* ``MessageNotHandledException`` (an assert no rule takes): a hidden sink rule takes every
  fact kind, so it cannot happen (durable_rules also crashed in ``delete_state`` after one); a
  sample that reaches no label raises :class:`RuleError`, never a silent default.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import durable_rules_engine as dre
from durable import engine as durable_engine

from framework.core.errors import ConfigError, Problem, RuleError, ValidationError
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.behaviour.persona import Persona
from simulator.expert_system.compiler import CLOSE_KIND, STAGE_KIND, compile_rules
from simulator.expert_system.facts import BASE_FACTS, sample_fields, share_facts
from simulator.expert_system.language import Rule, RuleFile, load_rules

RULES_DIR = Path(__file__).resolve().parent.parent / "rules"
_SID = "sample"
_CLOSE_JSON = json.dumps({"sid": _SID, "kind": CLOSE_KIND})
#: Held around every use of durable_rules' C core (it is not thread-safe; see the module docs).
DURABLE_LOCK = threading.RLock()


class _SyncHost(durable_engine.Host):  # type: ignore[misc]  # durable_rules has no type hints
    """A durable_rules Host without the background dispatch threads (we drive it synchronously)."""

    def _run(self) -> None:  # durable starts 0.2 s timer threads here; not needed
        return None


@dataclass
class Judgement:
    """The expert system's verdict on one sample."""

    label: str
    fired: list[Rule] = field(default_factory=list)
    deciding: Rule | None = None
    facts: dict[str, Any] = field(default_factory=dict)

    def derived(self) -> list[str]:
        return [r.target for r in self.fired if r.conclusion == "emit"]


class RuleEngine:
    """A compiled rule file on a private durable_rules Host.

    The ruleset is registered through durable's ``Host`` (one per engine), and evaluated by
    driving durable's engine directly (assert, start action, complete action): each rule action
    is a plain Python call, so an exception in it propagates (durable's Python layer would
    swallow it into ``c.s.exception``), and no JSON round trip of the session state is needed per
    firing, which is what bounds throughput (SPEC section 11).
    """

    def __init__(self, rules: RuleFile, name: str = "persona") -> None:
        self.rules = rules
        self.levels = rules.levels
        self._fired: list[Rule] = []
        self._labels: list[Rule] = []
        self.name = f"rules_{name}"
        self.samples = 0
        self.firings = 0
        actions = {r.index: _unused_action for r in rules.rules}
        ruleset_name, definition = compile_rules(rules, self.name, actions)
        with DURABLE_LOCK:
            self._host = _SyncHost()
            try:
                self._host.register_rulesets({ruleset_name: definition})
            except Exception as exc:  # noqa: BLE001 - durable's own limits, beyond what language.py checks
                why = (
                    f"durable_rules cannot build this rule file ({exc}): too many rules share one "
                    "pattern or too many alternatives; see the limits in docs/simulator.md"
                )
                raise ValidationError([Problem(rules.file, 1, 1, why)]) from None
            self._ruleset = self._host.get_ruleset(ruleset_name)
        self._h = self._ruleset._handle
        # durable names the rules r_0, r_1, ... in compile order (the file's order, then hidden rules)
        self._by_key: dict[str, Rule | None] = {f"r_{r.index}": r for r in rules.rules}
        self._by_key.update({k: None for k in definition if k not in self._by_key})
        self._emit_json = {
            r.index: json.dumps({"sid": _SID, "kind": r.target})
            for r in rules.rules
            if r.conclusion == "emit"
        }
        self._stage_json = {
            lv: json.dumps({"sid": _SID, "kind": STAGE_KIND, "level": lv}) for lv in self.levels
        }
        self._sample_fields = sorted(
            {t.field for r in rules.rules for p in r.patterns if "sample" in p.kinds for t in p.tests}
        )
        self._values = self._referenced_values(rules)
        # per level: for each rule, the derived-fact alternatives every positive pattern needs
        self._needs: dict[int, list[list[frozenset[str]]]] = {}
        for r in rules.rules:
            needs = [frozenset(p.kinds) for p in r.patterns if not p.negated and p.kinds[0] not in BASE_FACTS]
            self._needs.setdefault(r.priority, []).append(needs)

    @staticmethod
    def _referenced_values(rules: RuleFile) -> dict[str, frozenset[str] | None]:
        """Per base kind with a ``value`` field: the values rules test (None: any value matters)."""
        out: dict[str, set[str] | None] = {}
        for r in rules.rules:
            for p in r.patterns:
                kind = p.kinds[0]
                if kind == "sample" or kind not in BASE_FACTS:
                    continue
                tests = [t for t in p.tests if t.field == "value" and t.op == "=="]
                if not tests:
                    out[kind] = None
                elif out.get(kind, set()) is not None:
                    cur = out.setdefault(kind, set())
                    assert cur is not None
                    cur.update(str(v) for v in tests[0].values)
        return {k: (None if v is None else frozenset(v)) for k, v in out.items()}

    def _level_possible(self, level: int, derived: set[str]) -> bool:
        """Whether some rule of ``level`` has all the derived facts its positive patterns need."""
        for needs in self._needs.get(level, ()):
            if all(alts & derived for alts in needs):
                return True
        return False

    @classmethod
    def from_file(cls, path: str | Path, name: str | None = None) -> RuleEngine:
        p = Path(path)
        return cls(load_rules(p), name or p.stem)

    # ------------------------------------------------------------------ driving durable_rules
    def _fire(self, rule: Rule) -> None:
        """The action of ``rule``: record it; emit its fact or record its label."""
        self._fired.append(rule)
        if rule.conclusion == "label":
            self._labels.append(rule)
        else:
            dre.assert_fact(self._h, self._emit_json[rule.index])  # codes 1/2: unused / already known

    def _assert(self, fact_json: str) -> None:
        """Assert one fact and run every rule action it enables, to completion."""
        h = self._h
        code, handle = dre.assert_fact(h, fact_json)
        if code in (1, 2):  # not handled / already observed
            return
        if code == 3:
            handle = 0
        result = dre.start_action_for_state(h, handle)
        if not result:
            return
        message = result[1]
        while message:
            key = message[2 : message.index('"', 2)]
            rule = self._by_key.get(key)
            if rule is not None:
                try:
                    self._fire(rule)
                except BaseException as exc:
                    dre.abandon_action(h, handle)
                    raise RuleError(
                        f"{rule.file}:{rule.line}:{rule.col}: rule {rule.name} failed: "
                        f"{type(exc).__name__}: {exc}"
                    ) from exc
            message = dre.complete_and_start_action(h, handle)

    def evaluate_facts(self, sample: dict[str, Any], extra: Sequence[dict[str, Any]] = ()) -> Judgement:
        """Run the rules over a ``sample`` fact (fields as :func:`sample_fields`) and extra facts.

        Thread-safe: evaluations take turns under :data:`DURABLE_LOCK`.
        """
        with DURABLE_LOCK:
            return self._evaluate(sample, extra)

    def _evaluate(self, sample: dict[str, Any], extra: Sequence[dict[str, Any]]) -> Judgement:
        self._fired.clear()
        self._labels.clear()
        try:
            fact = {"sid": _SID, "kind": "sample"}
            for name in self._sample_fields:
                fact[name] = sample[name]
            self._assert(json.dumps(fact))
            values = self._values
            for f in extra:
                kind = f["kind"]
                if kind in values:
                    allowed = values[kind]
                    if allowed is None or f.get("value") in allowed:
                        self._assert(json.dumps({"sid": _SID, **f}))
            derived: set[str] = set()
            for level in self.levels:
                derived.update(r.target for r in self._fired if r.conclusion == "emit")
                if not self._level_possible(level, derived):
                    continue
                self._assert(self._stage_json[level])
                if self._labels:
                    break
        finally:
            # durable_rules 2.0.28 crashes (segfault / abort) in delete_state for a session in
            # which no rule action ran: run the no-op closing rule first in that case.
            if not self._fired:
                self._assert(_CLOSE_JSON)
            dre.delete_state(self._h, _SID)
        self.samples += 1
        self.firings += len(self._fired)
        if not self._labels:
            raise RuleError(
                f"{self.rules.file}: no rule concluded a label for this sample "
                f"(fired: {', '.join(r.name for r in self._fired) or 'none'}); add a rule "
                "that labels such samples (e.g. a low-priority 'then label neutral')"
            )
        deciding = min(self._labels, key=lambda r: r.index)
        return Judgement(label=deciding.target, fired=list(self._fired), deciding=deciding, facts=sample)

    def judge(
        self,
        before: RoundObservation,
        robot_before: ExpressiveState,
        action: str,
        after: RoundObservation,
        features: Any = None,
    ) -> Judgement:
        """The label (with its trace) of ``action`` taken in ``robot_before`` between two rounds.

        ``features`` may pass the sample's 51-column vector when the caller has computed it.
        """
        fields = sample_fields(before, robot_before, action, after, features)
        extra = (
            share_facts("emotion", after.emotions)
            + share_facts("emotion_before", before.emotions)
            + share_facts("gaze", after.gaze)
        )
        return self.evaluate_facts(fields, extra)


def _unused_action(c: Any) -> None:  # pragma: no cover - actions are driven by RuleEngine._assert
    raise AssertionError("durable's action layer is not used")


def rules_path(persona: str) -> Path:
    """The rule file of a shipped persona (``simulator/rules/<persona>.rules``)."""
    return RULES_DIR / f"{persona}.rules"


def persona_rules(persona: Persona) -> Path:
    """The rule file that judges ``persona``: ``simulator/rules/<name>.rules``; a
    :class:`ConfigError` naming the persona file when there is none."""
    path = rules_path(persona.name)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in RULES_DIR.glob("*.rules")))
        raise ConfigError(
            f"{persona.file or persona.name}: persona {persona.name!r} has no rule file "
            f"(expected {path}; personas with rules: {known})"
        )
    return path


_ENGINES: dict[tuple[str, float], RuleEngine] = {}


def engine_for(path: str | Path) -> RuleEngine:
    """A cached engine per rule file (one per process: compiling ~70 rules takes a few ms)."""
    p = Path(path)
    try:
        key = (str(p.resolve()), p.stat().st_mtime)
    except OSError as exc:
        raise ValidationError([Problem(str(p), 1, 1, f"cannot read rule file: {exc.strerror}")]) from None
    with DURABLE_LOCK:
        eng = _ENGINES.get(key)
        if eng is None:
            eng = RuleEngine.from_file(p)
            _ENGINES[key] = eng
    return eng
