"""A tiny, safe expression language for conditions and computed values in activity scripts.

Conditions such as ``perception.emotion.happy > 0.3 and round < 6`` are parsed with Python's
:mod:`ast` and then *interpreted* node by node over a whitelist; nothing is ever passed to
``eval``. What the language has:

* an expression may be wrapped in braces like a template field (``"{times}"``);
* literals: numbers, strings, ``true``/``false``/``null`` (also ``True``/``False``/``None``),
  lists ``[1, 2]``;
* variables and dotted paths into mappings: ``score``, ``perception.gaze.contact``,
  ``event.text``; indexing with ``[...]``: ``questions[0]``, ``robot["volume"]``;
* arithmetic ``+ - * / // %`` (``*`` only on numbers, so ``"a" * 10**9`` is impossible; there is
  no ``**``), unary ``-`` and ``not``;
* comparisons ``== != < <= > >=`` (chainable: ``0 < x < 1``), ``in`` / ``not in``;
* ``and`` / ``or`` (short-circuit), and the functions ``len``, ``min``, ``max``, ``abs``,
  ``round``, ``int``, ``float``, ``str``, ``lower``, ``upper``, ``contains``.

Attribute access never touches Python attributes: ``a.b`` means ``a["b"]`` on a mapping, so an
expression can only read the plain data it is given. Expressions are bounded in length and
nesting. Errors are :class:`ExpressionError` with a 0-based character offset, so the validator
can point at the place in the file.
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

MAX_EXPRESSION_CHARS = 1000
MAX_EXPRESSION_DEPTH = 32

_CONSTANT_NAMES: dict[str, Any] = {
    "true": True,
    "false": False,
    "null": None,
    "none": None,
    "True": True,
    "False": False,
    "None": None,
}


def _contains(container: Any, item: Any) -> bool:
    return item in container


def _lower(s: Any) -> str:
    return str(s).lower()


def _upper(s: Any) -> str:
    return str(s).upper()


FUNCTIONS: dict[str, Callable[..., Any]] = {
    "len": len,
    "min": min,
    "max": max,
    "abs": abs,
    "round": round,
    "int": int,
    "float": float,
    "str": str,
    "lower": _lower,
    "upper": _upper,
    "contains": _contains,
}

_BINOPS: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
}
_BINOP_SYMBOLS: dict[type[ast.operator], str] = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.Pow: "**",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitAnd: "&",
    ast.BitXor: "^",
    ast.MatMult: "@",
}
_CMPOPS: dict[type[ast.cmpop], Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
}


class ExpressionError(ValueError):
    """A malformed expression (``offset`` is 0-based into the source) or a failed evaluation."""

    def __init__(self, message: str, offset: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.offset = offset


@dataclass(frozen=True)
class Reference:
    """A variable reference: its root name and the constant path after it (``a.b[0]``)."""

    root: str
    path: tuple[str | int, ...]
    offset: int

    @property
    def dotted(self) -> str:
        out = self.root
        for p in self.path:
            out += f".{p}" if isinstance(p, str) else f"[{p}]"
        return out


@dataclass(frozen=True)
class Expression:
    """A parsed, checked expression; :meth:`evaluate` interprets it over plain data."""

    source: str
    tree: ast.expr = field(repr=False, compare=False)

    @classmethod
    def parse(cls, source: str) -> Expression:
        """Parse ``source``; raise :class:`ExpressionError` if it is not in the language."""
        if not isinstance(source, str):
            raise ExpressionError(f"expected an expression string, got {type(source).__name__}")
        text = source.strip()
        if not text:
            raise ExpressionError("empty expression")
        if len(text) > MAX_EXPRESSION_CHARS:
            raise ExpressionError(f"expression longer than {MAX_EXPRESSION_CHARS} characters")
        lead = len(source) - len(source.lstrip())
        if text.startswith("{") and text.endswith("}") and text.count("{") == 1 and text.count("}") == 1:
            # "{times}" where an expression is expected: accept the template-style spelling
            inner = text[1:-1]
            lead += 1 + len(inner) - len(inner.lstrip())
            text = inner.strip()
            if not text:
                raise ExpressionError("empty expression")
        try:
            tree = ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            off = max(0, (exc.offset or 1) - 1) + lead
            raise ExpressionError(f"syntax error: {exc.msg}", off) from None
        except (ValueError, RecursionError, MemoryError):
            raise ExpressionError("expression cannot be parsed") from None
        _check(tree, 0, lead)
        return cls(source, tree)

    def references(self) -> list[Reference]:
        """Every variable reference, in source order (function names excluded)."""
        refs: list[Reference] = []
        lead = len(self.source) - len(self.source.lstrip())
        if self.source.strip().startswith("{"):
            inner = self.source.strip()[1:]
            lead += 1 + len(inner) - len(inner.lstrip())
        _collect(self.tree, refs, lead)
        return sorted(refs, key=lambda r: r.offset)

    def evaluate(self, env: Mapping[str, Any]) -> Any:
        """The value of the expression; :class:`ExpressionError` on a runtime problem."""
        try:
            return _eval(self.tree, env)
        except ExpressionError:
            raise
        except (TypeError, ValueError, ZeroDivisionError, OverflowError) as exc:
            raise ExpressionError(f"cannot evaluate {self.source.strip()!r}: {exc}") from None

    def test(self, env: Mapping[str, Any]) -> bool:
        """The expression's truth value (for conditions)."""
        return bool(self.evaluate(env))

    def __str__(self) -> str:
        return self.source.strip()


def _check(node: ast.AST, depth: int, lead: int) -> None:
    """Reject every node kind outside the whitelist."""
    if depth > MAX_EXPRESSION_DEPTH:
        raise ExpressionError(f"expression nested deeper than {MAX_EXPRESSION_DEPTH} levels")
    off = getattr(node, "col_offset", 0) + lead
    match node:
        case ast.Constant(value=v):
            if not isinstance(v, int | float | str | bool) and v is not None:
                raise ExpressionError(f"constant {v!r} is not allowed", off)
        case ast.Name():
            pass
        case ast.Attribute(value=v):
            _check(v, depth + 1, lead)
        case ast.Subscript(value=v, slice=s):
            if isinstance(s, ast.Slice):
                raise ExpressionError("slices are not allowed", off)
            _check(v, depth + 1, lead)
            _check(s, depth + 1, lead)
        case ast.BoolOp(values=vs):
            for v in vs:
                _check(v, depth + 1, lead)
        case ast.UnaryOp(op=op, operand=v):
            if not isinstance(op, ast.Not | ast.USub | ast.UAdd):
                raise ExpressionError("operator '~' is not allowed", off)
            _check(v, depth + 1, lead)
        case ast.BinOp(left=a, op=op, right=b):
            if type(op) not in _BINOPS:
                sym = _BINOP_SYMBOLS.get(type(op), type(op).__name__)
                raise ExpressionError(f"operator '{sym}' is not allowed", off)
            _check(a, depth + 1, lead)
            _check(b, depth + 1, lead)
        case ast.Compare(left=a, ops=ops, comparators=cs):
            for cop in ops:
                if type(cop) not in _CMPOPS:
                    raise ExpressionError("'is' comparisons are not allowed; use == or !=", off)
            _check(a, depth + 1, lead)
            for c in cs:
                _check(c, depth + 1, lead)
        case ast.List(elts=es) | ast.Tuple(elts=es):
            for e in es:
                _check(e, depth + 1, lead)
        case ast.Call(func=f, args=args, keywords=kws):
            if not isinstance(f, ast.Name):
                raise ExpressionError(
                    f"only plain function calls are allowed (functions: {', '.join(sorted(FUNCTIONS))})", off
                )
            if f.id not in FUNCTIONS:
                raise ExpressionError(
                    f"unknown function '{f.id}' (allowed: {', '.join(sorted(FUNCTIONS))})", off
                )
            if kws:
                raise ExpressionError("keyword arguments are not allowed", off)
            for a in args:
                _check(a, depth + 1, lead)
        case ast.IfExp():
            raise ExpressionError("'x if c else y' is not allowed; use an if step", off)
        case _:
            raise ExpressionError(f"{type(node).__name__} is not allowed in an expression", off)


def _path_of(node: ast.expr) -> tuple[str, tuple[str | int, ...]] | None:
    """``a.b[0]`` -> ("a", ("b", 0)) when the whole chain is constant, else None."""
    parts: list[str | int] = []
    while True:
        if isinstance(node, ast.Attribute):
            parts.append(node.attr)
            node = node.value
        elif (
            isinstance(node, ast.Subscript)
            and isinstance(node.slice, ast.Constant)
            and isinstance(node.slice.value, str | int)
            and not isinstance(node.slice.value, bool)
        ):
            parts.append(node.slice.value)
            node = node.value
        elif isinstance(node, ast.Name):
            return node.id, tuple(reversed(parts))
        else:
            return None


def _collect(node: ast.AST, refs: list[Reference], lead: int) -> None:
    if isinstance(node, ast.Attribute | ast.Subscript | ast.Name):
        p = _path_of(node)
        if p is not None:
            root, path = p
            if root not in _CONSTANT_NAMES:
                refs.append(Reference(root, path, _root_offset(node) + lead))
            return
    if isinstance(node, ast.Call):
        for a in node.args:
            _collect(a, refs, lead)
        return
    for child in ast.iter_child_nodes(node):
        _collect(child, refs, lead)


def _root_offset(node: ast.AST) -> int:
    while isinstance(node, ast.Attribute | ast.Subscript):
        node = node.value
    return getattr(node, "col_offset", 0)


def _get(container: Any, key: Any, shown: str) -> Any:
    if isinstance(container, Mapping):
        if key in container:
            return container[key]
        raise ExpressionError(f"'{shown}' has no key {key!r}")
    if isinstance(container, list | tuple | str) and isinstance(key, int) and not isinstance(key, bool):
        try:
            return container[key]
        except IndexError:
            raise ExpressionError(
                f"index {key} is out of range for '{shown}' (length {len(container)})"
            ) from None
    raise ExpressionError(f"cannot look up {key!r} in '{shown}' ({type(container).__name__})")


def _eval(node: ast.AST, env: Mapping[str, Any]) -> Any:
    match node:
        case ast.Constant(value=v):
            return v
        case ast.Name(id=name):
            if name in env:
                return env[name]
            if name in _CONSTANT_NAMES:
                return _CONSTANT_NAMES[name]
            raise ExpressionError(f"undefined variable '{name}'")
        case ast.Attribute(value=v, attr=attr):
            return _get(_eval(v, env), attr, ast.unparse(v))
        case ast.Subscript(value=v, slice=s):
            return _get(_eval(v, env), _eval(s, env), ast.unparse(v))
        case ast.BoolOp(op=ast.And(), values=vs):
            result: Any = True
            for v in vs:
                result = _eval(v, env)
                if not result:
                    return result
            return result
        case ast.BoolOp(op=ast.Or(), values=vs):
            result = False
            for v in vs:
                result = _eval(v, env)
                if result:
                    return result
            return result
        case ast.UnaryOp(op=ast.Not(), operand=v):
            return not _eval(v, env)
        case ast.UnaryOp(op=ast.USub(), operand=v):
            return -_number(_eval(v, env), "-")
        case ast.UnaryOp(op=ast.UAdd(), operand=v):
            return +_number(_eval(v, env), "+")
        case ast.BinOp(left=a, op=op, right=b):
            x, y = _eval(a, env), _eval(b, env)
            if isinstance(op, ast.Mult | ast.Div | ast.FloorDiv | ast.Mod):
                _number(x, _BINOP_SYMBOLS[type(op)])
                _number(y, _BINOP_SYMBOLS[type(op)])
            return _BINOPS[type(op)](x, y)
        case ast.Compare(left=a, ops=ops, comparators=cs):
            left = _eval(a, env)
            for cop, c in zip(ops, cs, strict=True):
                right = _eval(c, env)
                if not _CMPOPS[type(cop)](left, right):
                    return False
                left = right
            return True
        case ast.List(elts=es) | ast.Tuple(elts=es):
            return [_eval(e, env) for e in es]
        case ast.Call(func=ast.Name(id=fname), args=args):
            return FUNCTIONS[fname](*[_eval(a, env) for a in args])
    raise ExpressionError(f"{type(node).__name__} is not allowed")  # pragma: no cover - _check


def _number(v: Any, op: str) -> Any:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ExpressionError(f"operator '{op}' needs numbers, got {type(v).__name__} {v!r}")
    return v
