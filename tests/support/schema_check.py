"""Check activity scripts against the generated JSON Schema the way an editor does.

Editors (YAML language servers) read YAML 1.2, where ``on``, ``yes``, ``no``, ``off`` are plain
strings; PyYAML implements YAML 1.1, where they are booleans (a handler's ``on:`` key would
become ``True``). :class:`Yaml12Loader` is PyYAML's SafeLoader with the YAML 1.2 core-schema
booleans (``true``/``false`` only).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from framework.dsl.json_schema import build_schema


class Yaml12Loader(yaml.SafeLoader):
    """SafeLoader whose implicit booleans are YAML 1.2's: ``true``/``false`` only."""


Yaml12Loader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)


def load_yaml12(path: str | Path) -> Any:
    return yaml.load(Path(path).read_text(encoding="utf-8"), Loader=Yaml12Loader)  # noqa: S506 - safe


_CACHE: dict[tuple[tuple[str, int], ...], jsonschema.protocols.Validator] = {}


def validator() -> jsonschema.protocols.Validator:
    """A Draft 2020-12 validator of the schema ``hri schema`` prints now (the registered actions
    may change during a test session: one validator per set of actions)."""
    from framework.interaction.action import ACTIONS

    key = tuple((name, id(cls)) for name, cls in ACTIONS.items())
    if key not in _CACHE:
        schema = build_schema()
        jsonschema.Draft202012Validator.check_schema(schema)
        _CACHE[key] = jsonschema.Draft202012Validator(schema)
    return _CACHE[key]


def schema_errors(data: Any) -> list[str]:
    """Every schema error of a script's data, as ``path: message`` (empty = valid)."""
    return [
        f"{'/'.join(str(p) for p in e.absolute_path) or '(top)'}: {e.message}"
        for e in validator().iter_errors(data)
    ]
