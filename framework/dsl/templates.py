"""Safe ``{variable}`` templating for the text of activity scripts.

A template is plain text with fields in braces: ``"Question {loop.index}: {question}"``. A field
holds an expression of :mod:`framework.dsl.conditions` (usually a variable or a dotted path, but
``{score * 10}`` or ``{len(questions)}`` work too); ``{{`` and ``}}`` are literal braces. Nothing
is evaluated with ``eval`` and there are no format specs or attribute lookups on Python
objects, so a template can only show the plain data the script can see.

A template that is exactly one field (``"{count}"``) renders to the field's *value* with its
type kept when used as an action parameter (:meth:`Template.value`), so ``seconds: "{pause}"``
passes a number.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from framework.dsl.conditions import Expression, ExpressionError, Reference


class TemplateError(ValueError):
    """A malformed template; ``offset`` is the 0-based position in the template text."""

    def __init__(self, message: str, offset: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.offset = offset


@dataclass(frozen=True)
class Field:
    expression: Expression
    offset: int  # offset of the expression text inside the template


@dataclass(frozen=True)
class Template:
    """A parsed template: literal text parts and expression fields, alternating."""

    source: str
    parts: tuple[str | Field, ...]

    @classmethod
    def parse(cls, source: str) -> Template:
        """Parse ``source``; :class:`TemplateError` on unbalanced braces or a bad field."""
        parts: list[str | Field] = []
        buf: list[str] = []
        i, n = 0, len(source)
        while i < n:
            c = source[i]
            if c == "{":
                if source.startswith("{{", i):
                    buf.append("{")
                    i += 2
                    continue
                end = source.find("}", i + 1)
                nested = source.find("{", i + 1)
                if end < 0 or (0 <= nested < end):
                    raise TemplateError("unclosed '{' in template (write '{{' for a literal brace)", i)
                text = source[i + 1 : end]
                try:
                    expr = Expression.parse(text)
                except ExpressionError as exc:
                    raise TemplateError(
                        f"bad template field {{{text}}}: {exc.message}", i + 1 + exc.offset
                    ) from None
                if buf:
                    parts.append("".join(buf))
                    buf = []
                parts.append(Field(expr, i + 1))
                i = end + 1
            elif c == "}":
                if source.startswith("}}", i):
                    buf.append("}")
                    i += 2
                    continue
                raise TemplateError("single '}' in template (write '}}' for a literal brace)", i)
            else:
                buf.append(c)
                i += 1
        if buf:
            parts.append("".join(buf))
        return cls(source, tuple(parts))

    @property
    def is_static(self) -> bool:
        return all(isinstance(p, str) for p in self.parts)

    @property
    def single_field(self) -> Field | None:
        """The field if the template is exactly one field and nothing else."""
        if len(self.parts) == 1 and isinstance(self.parts[0], Field):
            return self.parts[0]
        return None

    def references(self) -> list[tuple[Reference, int]]:
        """Each variable reference with its offset in the template text."""
        out: list[tuple[Reference, int]] = []
        for p in self.parts:
            if isinstance(p, Field):
                for r in p.expression.references():
                    out.append((r, p.offset + r.offset))
        return out

    def render(self, env: Mapping[str, Any]) -> str:
        """The text with every field replaced by its value (ExpressionError if one fails)."""
        out: list[str] = []
        for p in self.parts:
            out.append(p if isinstance(p, str) else _show(p.expression.evaluate(env)))
        return "".join(out)

    def value(self, env: Mapping[str, Any]) -> Any:
        """Like :meth:`render`, but a single-field template keeps its value's type."""
        f = self.single_field
        if f is not None:
            return f.expression.evaluate(env)
        return self.render(env)

    def __str__(self) -> str:
        return self.source


def _show(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v - round(v)) > 1e-12 else str(int(round(v)))
    return str(v)


def render_value(value: Any, env: Mapping[str, Any]) -> Any:
    """Render every template string inside plain data (dicts, lists), keeping other values."""
    if isinstance(value, Template):
        return value.value(env)
    if isinstance(value, dict):
        return {k: render_value(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [render_value(v, env) for v in value]
    return value
