"""Function-local imports without a reason: the tree's rule is "function-local imports only where an
import is optional or heavy, each with a one-line reason" (docs/architecture.md).

An import inside a function (at any depth) needs a comment that says why it is not at the top of
its module, on its own line or on the line directly above it, such as ``# heavy: lightgbm``,
``# optional: qi`` or ``# keeps `hri --help` fast``. A tool directive alone (``# noqa: F401``,
``# type: ignore[...]``, ``# pragma: ...``) is not a reason.

Usage: ``python3 .ci/check_local_imports.py [PATH ...]`` (default: framework, actions, simulator,
from the repository root). Prints one ``path:line: statement`` per import without a reason and
exits 1 if there is any, else prints nothing and exits 0. Standard library only.
"""

from __future__ import annotations

import ast
import io
import re
import sys
import tokenize
from collections.abc import Iterator, Sequence
from pathlib import Path

ROOTS = ("framework", "actions", "simulator")
#: Tool directives, which say nothing about why an import is local.
_DIRECTIVE = re.compile(
    r"noqa(:\s*[A-Z]+[0-9]+(\s*,\s*[A-Z]+[0-9]+)*)?"
    r"|type:\s*ignore(\[[^\]]*\])?"
    r"|pragma:\s*no\s*(cover|branch)"
    r"|fmt:\s*(on|off|skip)"
)


def _is_reason(comment: str) -> bool:
    text = _DIRECTIVE.sub("", comment.lstrip("#")).strip(" #")
    return any(ch.isalpha() for ch in text)


def _comments(source: str) -> dict[int, tuple[str, bool]]:
    """Line number -> (comment text, whether the comment is alone on its line)."""
    out: dict[int, tuple[str, bool]] = {}
    lines = source.splitlines()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            row, col = tok.start
            out[row] = (tok.string, not lines[row - 1][:col].strip())
    return out


def _local_imports(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    def walk(node: ast.AST, in_function: bool) -> Iterator[ast.Import | ast.ImportFrom]:
        for child in ast.iter_child_nodes(node):
            if in_function and isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child
            yield from walk(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)))

    yield from walk(tree, False)


def unexplained(path: Path) -> list[tuple[int, str]]:
    """(line, statement) of each function-local import in ``path`` without a reason comment."""
    source = path.read_text(encoding="utf-8")
    comments = _comments(source)
    lines = source.splitlines()
    out = []
    for node in _local_imports(ast.parse(source, str(path))):
        end = node.end_lineno or node.lineno
        own = [comments[n][0] for n in range(node.lineno, end + 1) if n in comments]
        above = comments.get(node.lineno - 1)
        if above is not None and above[1]:
            own.append(above[0])
        if not any(_is_reason(c) for c in own):
            out.append((node.lineno, lines[node.lineno - 1].strip()))
    return out


def _files(paths: Sequence[str]) -> Iterator[Path]:
    for p in map(Path, paths):
        yield from sorted(p.rglob("*.py")) if p.is_dir() else [p]


def main(argv: Sequence[str]) -> int:
    found = [(f, line, text) for f in _files(argv or ROOTS) for line, text in unexplained(f)]
    for f, line, text in found:
        print(f"{f}:{line}: {text}")
    if found:
        print(
            f"{len(found)} function-local import(s) without a reason: move each to the top of its module, "
            "or say on its line (or the line above) why it is local (heavy: ..., optional: ...)",
            file=sys.stderr,
        )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
