"""docs/architecture.md stays the map of the code: its layer table names every package and
module of framework/ and simulator/, and names nothing that is not one."""

from __future__ import annotations

import re
from pathlib import Path

from tests.support.paths import REPO_ROOT

DOC = REPO_ROOT / "docs" / "architecture.md"
ROOTS = ("framework", "simulator")
#: A layer-table row: | `framework/core` | `events` (...), ... |
ROW = re.compile(r"^\| `((?:framework|simulator)/[a-z_/]+)` \| (.*) \|$")
#: A module or subpackage name in backticks: `events`, `user_models/`.
NAME = re.compile(r"`([a-z_][a-z0-9_]*/?)`")


def layer_table(text: str) -> dict[str, set[str]]:
    """Package path -> the module names (``name``) and subpackages (``name/``) its row names."""
    rows: dict[str, set[str]] = {}
    for line in text.splitlines():
        found = ROW.match(line)
        if found is not None:
            assert found.group(1) not in rows, f"two rows for {found.group(1)}"
            rows[found.group(1)] = set(NAME.findall(found.group(2)))
    return rows


def packages(root: Path = REPO_ROOT) -> dict[str, set[str]]:
    """Package path (below the top-level packages) -> its modules (``name``) and subpackages (``name/``)."""
    out: dict[str, set[str]] = {}
    for top in ROOTS:
        for init in sorted((root / top).rglob("__init__.py")):
            pkg = init.parent
            if pkg == root / top:
                continue
            names = {p.stem for p in pkg.glob("*.py") if p.name != "__init__.py"}
            names |= {f"{d.name}/" for d in pkg.iterdir() if (d / "__init__.py").is_file()}
            out[pkg.relative_to(root).as_posix()] = names
    return out


def problems(rows: dict[str, set[str]], tree: dict[str, set[str]]) -> list[str]:
    out = [f"{pkg}: no row in the layer table" for pkg in sorted(set(tree) - set(rows))]
    out += [f"{pkg}: a row, but no such package" for pkg in sorted(set(rows) - set(tree))]
    for pkg in sorted(set(rows) & set(tree)):
        out += [f"{pkg}: {name} is not named in its row" for name in sorted(tree[pkg] - rows[pkg])]
        out += [f"{pkg}: its row names {name}, not a module of it" for name in sorted(rows[pkg] - tree[pkg])]
    return out


def test_the_layer_table_names_every_module_and_nothing_else() -> None:
    rows = layer_table(DOC.read_text(encoding="utf-8"))
    assert problems(rows, packages()) == []
    assert "framework/core" in rows and "signals" in rows["framework/core"]  # the table was found


def test_a_module_missing_from_the_table_or_a_stale_name_is_reported(tmp_path: Path) -> None:
    pkg = tmp_path / "framework" / "layer"
    (pkg / "sub").mkdir(parents=True)
    for f in ("__init__.py", "one.py", "two.py", "sub/__init__.py", "sub/leaf.py"):
        (pkg / f).write_text("", encoding="utf-8")
    (tmp_path / "simulator").mkdir()
    doc = (
        "| layer | what lives there |\n|---|---|\n"
        "| `framework/layer` | `one` (the first), `gone` (removed), `sub/` |\n"
    )
    assert problems(layer_table(doc), packages(tmp_path)) == [
        "framework/layer/sub: no row in the layer table",
        "framework/layer: two is not named in its row",
        "framework/layer: its row names gone, not a module of it",
    ]
