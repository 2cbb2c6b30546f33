"""Hostile model files for the model-file tests (issue 11's probe, rebuilt here).

* :data:`LGBM_VARIANTS` - edits of a real LightGBM text model, each with ``tree_sizes`` and
  the file checksum recomputed (as the probe did), that made LightGBM loop, crash, abort or
  read out of bounds, and that lleaves crashed on;
* :func:`popen_pickle` / :data:`PICKLE_VARIANTS` - pickles that call ``subprocess.Popen``
  through dotted names of modules the old allow-list admitted;
* :func:`write_model_file` - a model file with a given header and payload (checksum fixed);
* :func:`run_isolated` - run Python code in a subprocess with a timeout, so that a regression
  that segfaults or hangs fails the test instead of killing pytest.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tests.support.paths import REPO_ROOT


# -- LightGBM text edits ----------------------------------------------------------------------
def split_model(text: str) -> tuple[str, list[str], str]:
    """(header up to the first tree, tree blocks as LightGBM sizes them, the rest)."""
    start = text.index("\nTree=") + 1
    end = text.index("end of trees\n")
    body = text[start:end]
    blocks = [b for b in re.split(r"(?=^Tree=\d+\n)", body, flags=re.M) if b]
    return text[:start], blocks, text[end:]


def join_model(header: str, blocks: list[str], tail: str, *, fix_sizes: bool = True) -> str:
    if fix_sizes:
        sizes = " ".join(str(len(b)) for b in blocks)
        header = re.sub(r"^tree_sizes=.*$", f"tree_sizes={sizes}", header, count=1, flags=re.M)
    return header + "".join(blocks) + tail


def resize(text: str) -> str:
    """``text`` with ``tree_sizes`` recomputed from its tree blocks."""
    return join_model(*split_model(text))


def edit_tree(text: str, tree: int, key: str, change: Callable[[list[str]], list[str]]) -> str:
    """Change the values of ``key`` in tree ``tree`` and recompute ``tree_sizes``."""
    header, blocks, tail = split_model(text)

    def repl(m: re.Match[str]) -> str:
        return f"{key}={' '.join(change(m.group(1).split(' ') if m.group(1) else []))}"

    blocks[tree] = re.sub(rf"^{key}=(.*)$", repl, blocks[tree], count=1, flags=re.M)
    return join_model(header, blocks, tail)


def _set(i: int, value: str) -> Callable[[list[str]], list[str]]:
    def change(vals: list[str]) -> list[str]:
        vals = list(vals)
        vals[i] = value
        return vals

    return change


def _header(text: str, key: str, value: str) -> str:
    return re.sub(rf"^{key}=.*$", f"{key}={value}", text, count=1, flags=re.M)


def _tree_sizes(text: str, change: Callable[[list[int]], list[int]]) -> str:
    m = re.search(r"^tree_sizes=(.*)$", text, flags=re.M)
    assert m is not None
    sizes = change([int(v) for v in m.group(1).split(" ")])
    return _header(text, "tree_sizes", " ".join(map(str, sizes)))


def _num_leaves(text: str, delta: int) -> str:
    return edit_tree(text, 0, "num_leaves", lambda v: [str(int(v[0]) + delta)])


def _non_utf8(text: str) -> bytes:
    raw = text.encode("ascii")
    at = raw.index(b"feature_names=") + len(b"feature_names=")
    return raw[:at] + b"\xff" + raw[at + 1 :]


def _shared_child(text: str) -> str:
    header, blocks, tail = split_model(text)
    left = re.search(r"^left_child=(.*)$", blocks[0], flags=re.M)
    assert left is not None
    first = left.group(1).split(" ")[0]
    return edit_tree(text, 0, "right_child", _set(0, first))


#: name -> (what it does, edit of the model text). The first 8 broke LightGBM or lleaves
#: before the validation (issue 11); each must now be refused with one line.
LGBM_VARIANTS: dict[str, tuple[str, Callable[[str], str | bytes]]] = {
    "left_child_loop": (
        "left_child=0: the root is its own child (LightGBM looped forever)",
        lambda t: edit_tree(t, 0, "left_child", _set(0, "0")),
    ),
    "child_out_of_range": (
        "a child index past the nodes (segfault)",
        lambda t: edit_tree(t, 0, "right_child", _set(1, "1000")),
    ),
    "num_class_7": (
        "num_class=7 for a 3-class model (segfault / heap corruption)",
        lambda t: _header(t, "num_class", "7"),
    ),
    "num_leaves_larger": (
        "num_leaves larger than the arrays (abort / out-of-bounds read)",
        lambda t: _num_leaves(t, 5),
    ),
    "tree_sizes_wrong": (
        "tree_sizes that do not match the trees (abort)",
        lambda t: _tree_sizes(t, lambda s: [s[0] + 7] + s[1:]),
    ),
    "leaf_out_of_range": (
        "a leaf index past the leaves (ran, reading out of bounds)",
        lambda t: edit_tree(t, 0, "left_child", _set(1, "-100")),
    ),
    "feature_out_of_range": (
        "a split on feature 500 of 38 (ran, reading out of bounds)",
        lambda t: edit_tree(t, 0, "split_feature", _set(0, "500")),
    ),
    "non_utf8_byte": ("a non-UTF-8 byte (UnicodeDecodeError)", _non_utf8),
    "num_leaves_smaller": ("num_leaves smaller than the arrays", lambda t: _num_leaves(t, -2)),
    "tree_sizes_past_end": (
        "a tree size past the end of the text",
        lambda t: _tree_sizes(t, lambda s: s[:-1] + [10**9]),
    ),
    "nan_threshold": ("a NaN threshold", lambda t: edit_tree(t, 0, "threshold", _set(0, "nan"))),
    "categorical_split": (
        "a categorical decision type without categories (num_cat=0)",
        lambda t: edit_tree(t, 0, "decision_type", _set(0, "1")),
    ),
    "max_feature_idx_36": (
        "max_feature_idx=36: 37 inputs instead of 38",
        lambda t: _header(t, "max_feature_idx", "36"),
    ),
    "shared_child": ("both children of the root are the same node", _shared_child),
}


# -- pickles ----------------------------------------------------------------------------------
def _unicode(s: str) -> bytes:
    b = s.encode()
    return b"\x8c" + bytes([len(b)]) + b  # SHORT_BINUNICODE


def popen_pickle(module: str, attr: str, argv: list[str]) -> bytes:
    """A protocol-4 pickle that calls ``module.attr(argv)`` (STACK_GLOBAL with a dotted name)."""
    body = b"\x80\x04" + _unicode(module) + _unicode(attr) + b"\x93"
    body += b"](" + b"".join(_unicode(a) for a in argv) + b"e"  # [argv...]
    return body + b"\x85R."  # (argv,) -> call -> stop


#: The probe's four routes to subprocess.Popen, through modules the old allow-list admitted.
PICKLE_VARIANTS: dict[str, tuple[str, str]] = {
    "numpy.distutils": ("numpy.distutils.exec_command", "subprocess.Popen"),
    "joblib.testing": ("joblib.testing", "subprocess.Popen"),
    "scipy test utilities": ("scipy._lib._testutils", "subprocess.Popen"),
    "loky utilities": ("joblib.externals.loky.backend.utils", "subprocess.Popen"),
}


# -- files and processes ----------------------------------------------------------------------
def write_model_file(path: Path, header: dict[str, Any], payload: bytes, *, version: int = 2) -> Path:
    """A model file whose header checksum matches ``payload``."""
    header = {**header, "payload_size": len(payload), "payload_sha256": hashlib.sha256(payload).hexdigest()}
    magic = f"ADAPTIVE-HRI-MODEL {version}\n".encode()
    path.write_bytes(magic + json.dumps(header).encode() + b"\n" + payload)
    return path


def read_model_file(path: Path) -> tuple[dict[str, Any], bytes]:
    raw = path.read_bytes()
    _, head, payload = raw.split(b"\n", 2)
    return json.loads(head), payload


def run_isolated(code: str, *args: str, timeout: float = 120) -> dict[str, Any]:
    """Run ``code`` in a fresh interpreter (``sys.argv[1:]`` = ``args``); it prints one JSON
    object as its last line. A crash, a hang (``timeout``) or no JSON fails the caller's test."""
    env = {**os.environ, "HRI_BACKGROUND_COMPILE": "0", "PYTHONPATH": str(REPO_ROOT)}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code, *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=REPO_ROOT,
            env=env,
        )
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the subprocess did not finish within {timeout} s (a hang)") from None
    if proc.returncode != 0:
        raise AssertionError(
            f"the subprocess died with exit code {proc.returncode} (a crash?); stderr: {proc.stderr[-2000:]}"
        )
    lines = proc.stdout.strip().splitlines()
    if not lines:
        raise AssertionError(f"the subprocess printed nothing; stderr: {proc.stderr[-2000:]}")
    return dict(json.loads(lines[-1]))
