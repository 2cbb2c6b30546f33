"""The tree's rule on function-local imports (.ci/check_local_imports.py): each one says why it
is not at the top of its module; the check finds those that do not."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType

from tests.support.paths import REPO_ROOT

CHECKER = REPO_ROOT / ".ci" / "check_local_imports.py"


def _checker() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_local_imports", CHECKER)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _unexplained(tmp_path: Path, source: str) -> list[int]:
    path = tmp_path / "sample.py"
    path.write_text(textwrap.dedent(source), encoding="utf-8")
    return [line for line, _ in _checker().unexplained(path)]


def test_the_tree_gives_every_function_local_import_a_reason() -> None:
    out = subprocess.run(
        [sys.executable, str(CHECKER)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout == ""


def test_an_import_without_a_reason_is_listed(tmp_path: Path) -> None:
    source = """\
        import json  # module level: needs no reason


        def f():
            import csv
            # a comment two lines above does not count

            import io
            if True:
                from os import path
            return csv, io, path


        class C:
            def m(self):
                import zlib  # noqa: F401
                import lzma  # type: ignore[import-untyped]
                import bz2  # pragma: no cover
                return zlib, lzma, bz2
        """
    assert _unexplained(tmp_path, source) == [5, 8, 10, 16, 17, 18]


def test_a_reason_on_the_line_or_the_line_above_is_enough(tmp_path: Path) -> None:
    source = """\
        def f():
            import csv  # heavy: pretend
            # optional: pretend
            import io
            from os import (  # keeps `hri --help` fast
                path,
                sep,
            )
            import zlib  # noqa: F401  (optional: pretend)

            async def g():
                import lzma  # heavy: pretend
                return lzma

            return csv, io, path, sep, zlib, g
        """
    assert _unexplained(tmp_path, source) == []


def test_the_command_names_each_import_and_fails(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    import csv\n    return csv\n", encoding="utf-8")
    out = subprocess.run(
        [sys.executable, str(CHECKER), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 1
    assert out.stdout == f"{bad}:2: import csv\n"
    assert "1 function-local import(s) without a reason" in out.stderr
