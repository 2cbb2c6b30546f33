"""Compile a parsed rule file into a durable_rules ruleset definition.

Each rule becomes a ``when_all`` over durable_rules' ``m`` patterns, with the rule's priority
as ``pri``. Every rule also joins a *stage marker* fact (``{"kind": "_stage", "level": P}``):
the engine asserts the markers one priority level at a time, so a rule is activated only when
all facts of earlier levels exist. This is what makes ``none(...)`` mean what it says: a
durable_rules activation is not withdrawn when a fact it negates appears later, so without
levels a ``none(positive_emotion)`` rule could fire before ``positive_emotion`` is emitted.

The definition is built with the real ``durable.lang`` objects (``ruleset``, ``when_all``,
``none``, ``m``, ``pri``) and taken out of durable's module-level registry at once, so each
engine registers it on its own private :class:`durable.engine.Host`.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Mapping
from typing import Any

from durable import lang
from durable.lang import m, none, pri, when_all

from simulator.expert_system.language import Pattern, Rule, RuleFile, Test

STAGE_KIND = "_stage"
SINK_KIND = "_sink"
SINK_PRIORITY = 1_000_000


CLOSE_KIND = "_close"


def _close(c: Any) -> None:
    return None


def _never(c: Any) -> None:  # pragma: no cover - the sink rule cannot fire
    raise AssertionError("the sink rule fired")


Action = Callable[[Any], None]


def _field(name: str) -> Any:
    return getattr(m, name)


def _test_expr(t: Test) -> Any:
    f = _field(t.field)
    if t.op == "==":
        exprs = [f == v for v in t.values]
        return functools.reduce(operator.or_, exprs)
    if t.op == "!=":
        exprs = [f != v for v in t.values]
        return functools.reduce(operator.and_, exprs)
    v = t.values[0]
    return {"<": f < v, "<=": f <= v, ">": f > v, ">=": f >= v}[t.op]


def pattern_expr(p: Pattern) -> Any:
    """The durable_rules expression for one fact pattern (without ``none``)."""
    kinds = functools.reduce(operator.or_, [m.kind == k for k in p.kinds])
    expr = kinds
    for t in p.tests:
        expr = expr & _test_expr(t)
    return expr


def compile_rules(rf: RuleFile, name: str, actions: Mapping[int, Action]) -> tuple[str, dict[str, Any]]:
    """``(ruleset_name, definition)`` for ``host.register_rulesets({name: definition})``.

    ``actions[rule.index]`` is the Python callback of each rule.
    """
    rs = lang.ruleset(name)
    kinds = sorted(
        {"sample"}
        | {k for r in rf.rules for p in r.patterns for k in p.kinds}
        | {r.target for r in rf.rules if r.conclusion == "emit"}
    )
    try:
        with rs:
            for r in rf.rules:
                _compile_rule(r, actions[r.index])
            # A sink that never fires (its marker is never asserted) but takes every fact kind the
            # engine asserts, so no assert is ever "not handled": durable_rules 2.0.28 crashes
            # (abort / segfault) in delete_state after an unhandled assert in the same session.
            when_all(
                pri(SINK_PRIORITY),
                m.kind == SINK_KIND,
                functools.reduce(operator.or_, [m.kind == k for k in kinds]),
            )(_never)
            # Closing rule: lets the engine run one (no-op) action in a session where no rule
            # fired, because delete_state crashes on a session in which no action ever ran.
            when_all(pri(SINK_PRIORITY), m.kind == CLOSE_KIND)(_close)
        full_name, definition = rs.define()
    finally:
        lang._rulesets.pop(name, None)  # keep durable's global registry clean
    return full_name, definition


def _compile_rule(r: Rule, action: Action) -> None:
    # The stage marker comes first: durable_rules checks a none() when the join reaches it, so
    # the rest of the join must only be evaluated once the level's marker is asserted.
    items: list[Any] = [pri(r.priority), (m.kind == STAGE_KIND) & (m.level == r.priority)]
    for p in r.patterns:
        items.append(none(pattern_expr(p)) if p.negated else pattern_expr(p))
    when_all(*items)(action)
