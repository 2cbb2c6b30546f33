"""The simulated user's expert system: readable rule files compiled to durable_rules.

* :mod:`~simulator.expert_system.language` - the rule-file language (parser, static checks);
* :mod:`~simulator.expert_system.facts` - the facts rules see (the ``sample`` fact's fields);
* :mod:`~simulator.expert_system.compiler` - rule file -> durable_rules ruleset definition;
* :mod:`~simulator.expert_system.engine` - :class:`RuleEngine`: sample -> label + trace.
"""

from simulator.expert_system.engine import Judgement, RuleEngine, engine_for, rules_path
from simulator.expert_system.language import Rule, RuleFile, load_rules, parse_rules

__all__ = [
    "Judgement",
    "Rule",
    "RuleEngine",
    "RuleFile",
    "engine_for",
    "load_rules",
    "parse_rules",
    "rules_path",
]
