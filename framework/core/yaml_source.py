"""Safe, bounded, position-aware YAML loading.

Every YAML file the project reads (activity scripts, personas, configs) goes through
:func:`load_yaml`. It:

* builds only plain data (dict, list, str, int, float, bool, None): a tag that would construct a
  Python object is reported as a problem, never executed;
* bounds the input (file size, nesting depth, number of aliases, number of nodes after alias
  expansion), so an alias bomb or a huge document fails fast with a clear message;
* rejects duplicate mapping keys;
* remembers the ``line:col`` of every node, so a validator can map a path such as
  ``("steps", 3, "say", "text")`` back to the place in the file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from framework.core.errors import Problem, ValidationError

PathKey = tuple[str | int, ...]

MAX_FILE_BYTES = 2 * 1024 * 1024
MAX_DEPTH = 64
MAX_ALIASES = 256
MAX_NODES = 200_000

_PLAIN_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:map",
    "tag:yaml.org,2002:seq",
    "tag:yaml.org,2002:timestamp",
}


# A number in exponent notation without a sign or dot where YAML 1.1 (PyYAML) needs one:
# ``1.0e9`` and ``1e9`` are read as text, ``1.0e+9`` as a number.
_YAML11_TEXT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def yaml_number_hint(value: Any) -> str:
    """`` (YAML reads 1.0e9 as text; write 1.0e+9)`` for a text value that looks like a number in
    exponent notation (YAML 1.1 reads it as a string), else ``""``: appended to "not a number"
    messages."""
    if isinstance(value, str) and _YAML11_TEXT_NUMBER.fullmatch(value.strip()):
        mantissa, _, exp = value.strip().lower().partition("e")
        if "." not in mantissa:
            mantissa += ".0"
        sign = "" if exp.startswith(("-", "+")) else "+"
        return f" (YAML reads {value.strip()} as text; write {mantissa}e{sign}{exp})"
    return ""


@dataclass
class LoadedYaml:
    """Plain data loaded from a YAML file, with the 1-based position of every node."""

    file: str
    data: Any
    positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)
    key_positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)

    def position(self, path: PathKey, *, key: bool = False) -> tuple[int, int]:
        """Position of the node at ``path`` (or of its key), else of its nearest ancestor."""
        p = tuple(path)
        while True:
            if key and p in self.key_positions:
                return self.key_positions[p]
            if p in self.positions:
                return self.positions[p]
            if not p:
                return (1, 1)
            p = p[:-1]

    def problem(self, path: PathKey, message: str, *, key: bool = False) -> Problem:
        """A :class:`Problem` located at ``path``."""
        line, col = self.position(path, key=key)
        return Problem(self.file, line, col, message)


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that counts aliases and bounds nesting depth while composing."""

    def __init__(self, stream: str, file: str) -> None:
        super().__init__(stream)
        self._file = file
        self._aliases = 0
        self._depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
                raise _Abort(
                    Problem(
                        self._file,
                        mark.line + 1,
                        mark.column + 1,
                        f"too many aliases (more than {MAX_ALIASES}); refusing to expand",
                    )
                )
        self._depth += 1
        if self._depth > MAX_DEPTH:
            mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
            raise _Abort(
                Problem(
                    self._file,
                    mark.line + 1,
                    mark.column + 1,
                    f"document nested deeper than {MAX_DEPTH} levels",
                )
            )
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _Abort(Exception):
    def __init__(self, problem: Problem) -> None:
        self.problem = problem


def _pos(node: Node) -> tuple[int, int]:
    return (node.start_mark.line + 1, node.start_mark.column + 1)


class _Builder:
    def __init__(self, loader: _BoundedLoader, out: LoadedYaml) -> None:
        self.loader = loader
        self.out = out
        self.nodes = 0
        self.problems: list[Problem] = []

    def build(self, node: Node, path: PathKey) -> Any:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            line, col = _pos(node)
            raise _Abort(
                Problem(self.out.file, line, col, f"document expands to more than {MAX_NODES} nodes")
            )
        self.out.positions[path] = _pos(node)
        if node.tag not in _PLAIN_TAGS:
            line, col = _pos(node)
            self.problems.append(
                Problem(
                    self.out.file,
                    line,
                    col,
                    f"YAML tag {node.tag!r} is not allowed: scripts are data, "
                    "tags that construct objects are refused",
                )
            )
            return None
        if isinstance(node, ScalarNode):
            value = self.loader.construct_object(node)
            if node.tag == "tag:yaml.org,2002:timestamp":
                return str(node.value)
            return value
        if isinstance(node, SequenceNode):
            return [self.build(child, (*path, i)) for i, child in enumerate(node.value)]
        if isinstance(node, MappingNode):
            result: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, ScalarNode):
                    line, col = _pos(key_node)
                    self.problems.append(
                        Problem(self.out.file, line, col, "mapping keys must be plain scalars")
                    )
                    continue
                if key_node.tag == "tag:yaml.org,2002:merge":
                    line, col = _pos(key_node)
                    self.problems.append(
                        Problem(self.out.file, line, col, "merge keys ('<<') are not supported")
                    )
                    continue
                key = self.loader.construct_object(key_node)
                if not isinstance(key, str | int | float | bool) and key is not None:
                    key = str(key)
                if key in result:
                    line, col = _pos(key_node)
                    self.problems.append(Problem(self.out.file, line, col, f"duplicate key {key!r}"))
                    continue
                child_path = (*path, key)
                self.out.key_positions[child_path] = _pos(key_node)
                result[key] = self.build(value_node, child_path)
            return result
        return None  # pragma: no cover - yaml has no other node kinds


def _expanded_size(node: Node, memo: dict[int, int]) -> int:
    """Number of nodes after alias expansion, computed over shared nodes only once."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = 1  # guards against (impossible in YAML 1.1 composer) cycles
    size = 1
    if isinstance(node, SequenceNode):
        for child in node.value:
            size += _expanded_size(child, memo)
    elif isinstance(node, MappingNode):
        for k, v in node.value:
            size += _expanded_size(k, memo) + _expanded_size(v, memo)
    memo[key] = size
    return size


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [n for kv in node.value for n in kv]
    return []


def _where_limit_crossed(node: Node, memo: dict[int, int], budget: int) -> Node:
    """The node, in document order, at which the expanded size first exceeds ``budget``."""
    budget -= 1
    for child in _children(node):
        size = memo.get(id(child), 1)
        if size > budget:
            return _where_limit_crossed(child, memo, budget) if size > 1 and budget > 0 else child
        budget -= size
    return node


def load_yaml_text(text: str, file: str = "<string>") -> LoadedYaml:
    """Load YAML text safely; raise :class:`ValidationError` with positions on any problem."""
    out = LoadedYaml(file=file, data=None)
    if len(text.encode("utf-8", errors="replace")) > MAX_FILE_BYTES:
        raise ValidationError([Problem(file, 1, 1, f"file is larger than {MAX_FILE_BYTES // 1024} KiB")])
    loader = _BoundedLoader(text, file)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ValidationError([Problem(file, 1, 1, "file is empty: expected a YAML mapping")])
        memo: dict[int, int] = {}
        if _expanded_size(node, memo) > MAX_NODES:
            line, col = _pos(_where_limit_crossed(node, memo, MAX_NODES))
            raise _Abort(
                Problem(
                    file,
                    line,
                    col,
                    f"document expands to more than {MAX_NODES} nodes (alias expansion); refusing to load",
                )
            )
        builder = _Builder(loader, out)
        out.data = builder.build(node, ())
        if builder.problems:
            raise ValidationError(builder.problems)
    except _Abort as abort:
        raise ValidationError([abort.problem]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        what = exc.problem or exc.context or "invalid YAML"
        raise ValidationError([Problem(file, line, col, f"YAML syntax error: {what}")]) from None
    except yaml.YAMLError as exc:
        raise ValidationError([Problem(file, 1, 1, f"YAML error: {exc}")]) from None
    except RecursionError:
        raise ValidationError([Problem(file, 1, 1, "document nested too deeply")]) from None
    finally:
        loader.dispose()
    return out


def load_yaml(path: str | Path) -> LoadedYaml:
    """Load a YAML file safely (see module docs); errors name the file, line and column."""
    p = Path(path)
    name = str(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ValidationError([Problem(name, 1, 1, f"cannot read file: {exc.strerror}")]) from None
    if size > MAX_FILE_BYTES:
        raise ValidationError([Problem(name, 1, 1, f"file is larger than {MAX_FILE_BYTES // 1024} KiB")])
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValidationError([Problem(name, 1, 1, f"file is not UTF-8 text: {exc.reason}")]) from None
    except OSError as exc:
        raise ValidationError([Problem(name, 1, 1, f"cannot read file: {exc.strerror}")]) from None
    return load_yaml_text(text, name)
