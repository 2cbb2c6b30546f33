"""LightGBM text models checked before LightGBM or lleaves parses them.

LightGBM's own loader trusts its input: it slices the text by the header's ``tree_sizes``,
parses arrays without checking their lengths (``StringToArrayFast``), and walks trees by
their ``left_child`` / ``right_child`` indices without checking them. An edited model file
(values changed, sizes and checksum recomputed) therefore made it loop forever
(``left_child=0``), read or write out of bounds (an out-of-range child, leaf or feature index,
``num_class=7``) or abort (wrong ``num_leaves`` / ``tree_sizes``); lleaves, which compiles the
same text to machine code, crashed on the same files.

:func:`validate_lightgbm_text` accepts exactly what LightGBM 4 writes for an adaptive-hri
user model and nothing else, so that LightGBM and lleaves only ever see well-formed trees:

* the bytes: at most :data:`MAX_TEXT_BYTES`, printable ASCII and ``\\n`` only (a non-UTF-8
  byte, a control character or ``\\r`` is refused with its offset);
* the header, line by line in LightGBM's order: ``tree``, ``version=v4``, ``num_class``,
  ``num_tree_per_iteration`` (both must be the expected 3 classes), ``label_index=0``,
  ``max_feature_idx`` (the expected 38 inputs - 1), ``objective=multiclass num_class:3``,
  ``feature_names`` and ``feature_infos`` (one per input), ``tree_sizes`` (one per tree; each
  size must be the exact length of that tree's text, which is how LightGBM slices it);
  anything else (``average_output``, ``monotone_constraints``, unknown keys) is refused;
* every ``Tree=i`` block: the keys LightGBM writes, once each, in its order; ``num_leaves`` in
  1..:data:`MAX_LEAVES`; ``num_cat=0`` and ``is_linear=0`` (adaptive-hri never trains
  categorical or linear trees); every array has exactly the length ``num_leaves`` implies;
  numbers match a strict grammar and are finite; ``split_feature`` < the number of inputs;
  ``decision_type`` is a numerical split (no categorical bit, missing type none/zero/NaN);
  children: an index >= 0 is an internal node < ``num_leaves - 1``, a negative one is leaf
  ``~index`` < ``num_leaves``, and every node is reached exactly once from the root (the
  nodes form one tree: no loop, no shared or orphaned node);
* at most :data:`MAX_TREES` trees, a multiple of the number of classes, and at most
  :data:`MAX_TOTAL_LEAVES` leaves in all;
* the tail: ``end of trees``, ``feature_importances:`` (``name=count`` lines), an optional
  ``parameters:`` section of ``[key: value]`` lines, in which the parameters that name files,
  other machines or devices (``data``, ``valid``, ``forcedsplits_filename``, ``machines``,
  ``num_machines``, ``device_type``, ...) must have their empty defaults, because
  ``Booster.refit`` (online adaptation) builds a new booster from the loaded parameters; an
  optional ``pandas_categorical:null`` line. A ``parser:`` section is refused.

Every problem raises :class:`LightGBMTextError` (a ``ValueError``) with one line saying what
and where (tree, key, index); :func:`framework.learning.user_models.files.load_model` prefixes the
file name. The checks are linear in the size of the text (about 0.3 s for the paper's 1,500
trees of 80 leaves).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Largest LightGBM text accepted (the paper's model is ~13 MB).
MAX_TEXT_BYTES = 512 << 20
#: Most trees accepted (10,000 boosting rounds of 3 classes; the paper's model has 1,500).
MAX_TREES = 30_000
#: Most leaves of one tree (LightGBM's own limit for ``num_leaves``).
MAX_LEAVES = 131_072
#: Most leaves of all trees together.
MAX_TOTAL_LEAVES = 20_000_000

_HEADER_KEYS = (
    "version",
    "num_class",
    "num_tree_per_iteration",
    "label_index",
    "max_feature_idx",
    "objective",
    "feature_names",
    "feature_infos",
    "tree_sizes",
)
_TREE_KEYS = (
    "num_leaves",
    "num_cat",
    "split_feature",
    "split_gain",
    "threshold",
    "decision_type",
    "left_child",
    "right_child",
    "leaf_value",
    "leaf_weight",
    "leaf_count",
    "internal_value",
    "internal_weight",
    "internal_count",
    "is_linear",
    "shrinkage",
)
#: Tree arrays: key -> (length: "internal" = num_leaves - 1 or "leaves" = num_leaves, kind).
_ARRAYS: dict[str, tuple[str, str]] = {
    "split_feature": ("internal", "int"),
    "split_gain": ("internal", "float"),
    "threshold": ("internal", "float"),
    "decision_type": ("internal", "int"),
    "left_child": ("internal", "int"),
    "right_child": ("internal", "int"),
    "leaf_value": ("leaves", "float"),
    "leaf_weight": ("leaves", "float"),
    "leaf_count": ("leaves", "int"),
    "internal_value": ("internal", "float"),
    "internal_weight": ("internal", "float"),
    "internal_count": ("internal", "int"),
}
#: Tree arrays that prediction (LightGBM's or lleaves') reads: parsed and range-checked.
_PARSED = frozenset(
    {"split_feature", "threshold", "decision_type", "left_child", "right_child", "leaf_value"}
)
#: Parameters that must keep their (empty or default) value: files, other machines, devices,
#: and settings adaptive-hri never uses (refit would otherwise act on them).
_FIXED_PARAMS: dict[str, tuple[str, ...]] = {
    "data": ("",),
    "valid": ("",),
    "forcedsplits_filename": ("",),
    "forcedbins_filename": ("",),
    "machine_list_filename": ("",),
    "machines": ("",),
    "parser_config_file": ("",),
    "categorical_feature": ("",),
    "label_column": ("",),
    "weight_column": ("",),
    "group_column": ("",),
    "ignore_column": ("",),
    "num_machines": ("1",),
    "tree_learner": ("serial",),
    "device_type": ("cpu",),
    "linear_tree": ("0",),
    "boosting": ("gbdt",),
    "objective": ("multiclass",),
    "num_class": ("3",),
    "input_model": ("",),
    "output_model": ("",),
    "output_result": ("",),
    "convert_model": ("",),
    "init_score_file": ("",),
    "valid_data_initscores": ("",),
    "gpu_device_id_list": ("",),
}

_INT = r"-?[0-9]{1,10}"
_FLOAT = r"-?[0-9]+(?:\.[0-9]+)?(?:e[-+][0-9]{1,3})?"  # how LightGBM writes numbers (%g)
_INT_LIST = re.compile(rf"(?:{_INT}(?: {_INT})*)?")
_FLOAT_LIST = re.compile(rf"(?:{_FLOAT}(?: {_FLOAT})*)?")
_INT_RE = re.compile(_INT)
_FLOAT_RE = re.compile(_FLOAT)
#: Statistics arrays that prediction never reads: characters and count checked (3x faster).
_FLOAT_CHARS = re.compile(r"[-+.e0-9 ]*")
_BAD_CHAR = re.compile(r"[^\x20-\x7e\n]")
_NAME = re.compile(r"[A-Za-z0-9_.\-]{1,200}")
_INFO = re.compile(rf"none|\[{_FLOAT}:{_FLOAT}\]")
_PARAM = re.compile(r"\[([a-z0-9_]{1,100}): ([\x20-\x7e]{0,10000})\]")
_IMPORTANCE = re.compile(r"([A-Za-z0-9_.\-]{1,200})=([0-9]{1,19})")


class LightGBMTextError(ValueError):
    """A LightGBM text model that is not one adaptive-hri would load (one-line message)."""


def _fail(msg: str) -> LightGBMTextError:
    return LightGBMTextError(msg)


def _decode(data: bytes | str) -> str:
    if isinstance(data, str):
        try:
            raw = data.encode("utf-8")
        except UnicodeEncodeError as exc:  # lone surrogates
            raise _fail(f"LightGBM text model is not valid text (character {exc.start})") from None
    else:
        raw = bytes(data)
    if len(raw) > MAX_TEXT_BYTES:
        raise _fail(f"LightGBM text model is {len(raw)} bytes, more than the limit of {MAX_TEXT_BYTES}")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        byte = raw[exc.start]
        try:
            raw.decode("utf-8")
            what = "a non-ASCII character"
        except UnicodeDecodeError:
            what = "not UTF-8"
        line = raw.count(b"\n", 0, exc.start) + 1
        raise _fail(
            f"LightGBM text model has byte 0x{byte:02x} at offset {exc.start} (line {line}): "
            f"{what}; LightGBM models are plain ASCII"
        ) from None
    bad = _BAD_CHAR.search(text)
    if bad is not None:
        line = text.count("\n", 0, bad.start()) + 1
        raise _fail(
            f"LightGBM text model has control character {bad.group()!r} at offset {bad.start()} "
            f"(line {line}); LightGBM models are printable ASCII lines"
        )
    return text


def _int(value: str, what: str) -> int:
    if not _INT_RE.fullmatch(value):
        raise _fail(f"{what}: expected an integer, got {value[:40]!r}")
    return int(value)


def _array(value: str, n: int, kind: str, what: str, parse: bool = True) -> np.ndarray | None:
    """The ``n`` numbers of one tree line; only checked (not parsed: None) if ``parse`` is False."""
    if kind == "int":
        if not _INT_LIST.fullmatch(value):
            bad = next((t for t in value.split(" ") if not _INT_RE.fullmatch(t)), value[:40])
            raise _fail(f"{what}: {bad[:40]!r} is not an integer")
    elif not (_FLOAT_LIST if parse else _FLOAT_CHARS).fullmatch(value):
        bad = next((t for t in value.split(" ") if not _FLOAT_RE.fullmatch(t)), value[:40])
        raise _fail(f"{what}: {bad[:40]!r} is not a number")
    count = value.count(" ") + 1 if value else 0
    if "  " in value or value.startswith(" ") or value.endswith(" "):
        raise _fail(f"{what}: empty value (two spaces, or a space at either end)")
    if count != n:
        raise _fail(f"{what}: {count} values, expected {n}")
    if not parse:
        return None
    if not n:
        return np.zeros(0, dtype=np.int64 if kind == "int" else np.float64)
    arr = _parse(value, np.int64 if kind == "int" else np.float64)
    if arr.shape[0] != n:  # a token the character check let through but that is no number
        token = _INT_RE if kind == "int" else _FLOAT_RE
        bad = next((t for t in value.split(" ") if not token.fullmatch(t)), value[:40])
        raise _fail(f"{what}: {bad[:40]!r} is not {'an integer' if kind == 'int' else 'a number'}")
    if kind == "float" and not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise _fail(f"{what}[{i}]: {value.split(' ')[i][:40]!r} is not a finite number")
    return arr


def _parse(value: str, dtype: Any) -> np.ndarray:
    """Space-separated numbers (already checked character by character) as an array; a token
    that does not parse ends the array early (the caller compares the length)."""
    try:
        return np.fromstring(value, dtype=dtype, sep=" ")  # fast C parser, text mode
    except (AttributeError, ValueError):  # NumPy without text-mode fromstring
        try:
            return np.array(value.split(" "), dtype=dtype)
        except ValueError:
            return np.zeros(0, dtype=dtype)


def _check_structure(left: np.ndarray, right: np.ndarray, n_leaves: int, where: str) -> None:
    """Every internal node and leaf reached exactly once from the root."""
    n_internal = n_leaves - 1
    for name, child in (("left_child", left), ("right_child", right)):
        bad = np.flatnonzero((child >= n_internal) | (child < -n_leaves))
        if bad.size:
            i = int(bad[0])
            raise _fail(
                f"{where}: {name}[{i}] = {int(child[i])} is out of range (internal nodes "
                f"0..{n_internal - 1}, leaves -1..-{n_leaves})"
            )
    children = np.concatenate([left, right])
    parents = np.concatenate([np.arange(n_internal), np.arange(n_internal)])
    is_node = children >= 0
    node_in = np.bincount(children[is_node], minlength=n_internal)
    leaf_in = np.bincount(~children[~is_node], minlength=n_leaves)
    if node_in[0]:
        via = int(parents[is_node][children[is_node] == 0][0])
        raise _fail(f"{where}: the root (node 0) is a child of node {via} (the children form a loop)")
    bad = np.flatnonzero(node_in[1:] != 1)
    if bad.size:
        i = int(bad[0]) + 1
        raise _fail(f"{where}: node {i} is reached {int(node_in[i])} times, expected once")
    bad = np.flatnonzero(leaf_in != 1)
    if bad.size:
        i = int(bad[0])
        raise _fail(f"{where}: leaf {i} is reached {int(leaf_in[i])} times, expected once")
    # every node now has one parent: it is in the tree iff following parents reaches the root
    parent = np.zeros(n_internal, dtype=np.int64)
    parent[children[is_node]] = parents[is_node]
    up = parent
    for _ in range(max(1, int(n_internal).bit_length())):
        up = up[up]
    if np.any(up != 0):
        i = int(np.flatnonzero(up != 0)[0])
        raise _fail(f"{where}: node {i} is not reachable from the root (the children form a loop)")


def _check_tree(block: str, index: int, n_features: int) -> int:
    """One ``Tree=`` block (without its ``Tree=i`` line and trailing blank lines); its leaves."""
    where = f"tree {index}"
    lines = block.split("\n")
    keys = []
    values: dict[str, str] = {}
    for line in lines:
        key, sep, value = line.partition("=")
        if not sep:
            raise _fail(f"{where}: line {line[:40]!r} is not key=value")
        keys.append(key)
        values[key] = value
    if tuple(keys) != _TREE_KEYS:
        extra = [k for k in keys if k not in _TREE_KEYS]
        missing = [k for k in _TREE_KEYS if k not in keys]
        detail = (
            f"unexpected key {extra[0][:40]!r}"
            if extra
            else f"missing {missing[0]!r}"
            if missing
            else "keys repeated or out of order"
        )
        raise _fail(f"{where}: {detail} (expected {', '.join(_TREE_KEYS)})")
    n_leaves = _int(values["num_leaves"], f"{where}: num_leaves")
    if not 1 <= n_leaves <= MAX_LEAVES:
        raise _fail(f"{where}: num_leaves = {n_leaves}, expected 1..{MAX_LEAVES}")
    if _int(values["num_cat"], f"{where}: num_cat") != 0:
        raise _fail(f"{where}: num_cat = {values['num_cat']}: categorical splits are not supported")
    if values["is_linear"] != "0":
        raise _fail(f"{where}: is_linear = {values['is_linear'][:20]!r}: linear trees are not supported")
    _array(values["shrinkage"], 1, "float", f"{where}: shrinkage")
    arrays: dict[str, np.ndarray] = {}
    for key, (length, kind) in _ARRAYS.items():
        n = n_leaves - 1 if length == "internal" else n_leaves
        if key == "leaf_weight" and n_leaves == 1 and not values[key]:
            n = 0  # LightGBM writes no weight for a single-leaf tree (and does not read one)
        # parsed: what prediction uses; the rest (statistics) is checked for syntax and length
        arr = _array(values[key], n, kind, f"{where}: {key}", parse=key in _PARSED)
        if arr is not None:
            arrays[key] = arr
    if n_leaves == 1:
        return 1
    feature = arrays["split_feature"]
    bad = np.flatnonzero((feature < 0) | (feature >= n_features))
    if bad.size:
        i = int(bad[0])
        raise _fail(
            f"{where}: split_feature[{i}] = {int(feature[i])}, expected 0..{n_features - 1} "
            f"(the {n_features} model inputs)"
        )
    dtype = arrays["decision_type"]
    bad = np.flatnonzero((dtype < 0) | (dtype > 15) | ((dtype & 1) != 0) | (((dtype >> 2) & 3) == 3))
    if bad.size:
        i = int(bad[0])
        raise _fail(
            f"{where}: decision_type[{i}] = {int(dtype[i])} is not a numerical split "
            "(categorical bit set or unknown missing type)"
        )
    _check_structure(arrays["left_child"], arrays["right_child"], n_leaves, where)
    return n_leaves


def _check_header(lines: Sequence[str], n_features: int, n_classes: int) -> dict[str, str]:
    if not lines or lines[0] != "tree":
        raise _fail("not a LightGBM text model (expected the first line 'tree')")
    body = list(lines[1:])
    if body and body[-1] == "":
        body.pop()  # the blank line before the first tree
    values: dict[str, str] = {}
    keys = []
    for line in body:
        key, sep, value = line.partition("=")
        if not sep:
            raise _fail(f"LightGBM header: unexpected line {line[:40]!r}")
        keys.append(key)
        values[key] = value
    if tuple(keys) != _HEADER_KEYS:
        extra = [k for k in keys if k not in _HEADER_KEYS]
        missing = [k for k in _HEADER_KEYS if k not in keys]
        detail = (
            f"unexpected key {extra[0][:40]!r}"
            if extra
            else f"missing {missing[0]!r}"
            if missing
            else "keys repeated or out of order"
        )
        raise _fail(f"LightGBM header: {detail} (expected {', '.join(_HEADER_KEYS)})")
    if values["version"] != "v4":
        raise _fail(f"LightGBM header: version={values['version'][:20]}, expected v4 (LightGBM 4)")
    for key, expected in (
        ("num_class", n_classes),
        ("num_tree_per_iteration", n_classes),
        ("label_index", 0),
        ("max_feature_idx", n_features - 1),
    ):
        got = _int(values[key], f"LightGBM header: {key}")
        if got != expected:
            raise _fail(
                f"LightGBM header: {key}={got}, expected {expected} "
                f"({n_classes} classes, {n_features} model inputs)"
            )
    if values["objective"] != f"multiclass num_class:{n_classes}":
        raise _fail(
            f"LightGBM header: objective={values['objective'][:60]!r}, expected "
            f"'multiclass num_class:{n_classes}'"
        )
    for key, pattern in (("feature_names", _NAME), ("feature_infos", _INFO)):
        tokens = values[key].split(" ")
        if len(tokens) != n_features:
            raise _fail(f"LightGBM header: {key} has {len(tokens)} entries, expected {n_features}")
        bad = next((t for t in tokens if not pattern.fullmatch(t)), None)
        if bad is not None:
            raise _fail(f"LightGBM header: {key} entry {bad[:40]!r} is malformed")
    return values


def _check_tail(tail: str) -> dict[str, str]:
    lines = tail.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    pos = 0

    def expect(line: str) -> None:
        nonlocal pos
        got = lines[pos] if pos < len(lines) else "<end of text>"
        if got != line:
            raise _fail(f"LightGBM text after the trees: expected {line!r}, got {got[:40]!r}")
        pos += 1

    expect("end of trees")
    expect("")
    expect("feature_importances:")
    while pos < len(lines) and lines[pos]:
        if not _IMPORTANCE.fullmatch(lines[pos]):
            raise _fail(f"LightGBM feature_importances: malformed line {lines[pos][:40]!r}")
        pos += 1
    params: dict[str, str] = {}
    if pos + 1 < len(lines) and lines[pos + 1] == "parameters:":
        expect("")
        expect("parameters:")
        while pos < len(lines) and lines[pos]:
            m = _PARAM.fullmatch(lines[pos])
            if m is None:
                raise _fail(f"LightGBM parameters: malformed line {lines[pos][:40]!r}")
            if m.group(1) in params:
                raise _fail(f"LightGBM parameters: {m.group(1)!r} is given twice")
            params[m.group(1)] = m.group(2)
            pos += 1
        expect("")
        expect("end of parameters")
    if pos < len(lines):
        expect("")
        expect("pandas_categorical:null")
    if pos < len(lines):
        raise _fail(f"LightGBM text: unexpected line {lines[pos][:40]!r} after the model")
    for key, allowed in _FIXED_PARAMS.items():
        if key in params and params[key] not in allowed:
            raise _fail(
                f"LightGBM parameters: [{key}: {params[key][:40]}] is not allowed in a user model "
                f"(expected {' or '.join(repr(a) for a in allowed)})"
            )
    return params


def validate_lightgbm_text(data: bytes | str, *, n_features: int, n_classes: int) -> str:
    """The text of a LightGBM model after checking it completely (see the module docs).

    Raises :class:`LightGBMTextError` with a one-line reason. Returns the text unchanged.
    """
    with warnings.catch_warnings():  # NumPy warns when fromstring stops early; we check lengths
        warnings.simplefilter("ignore", DeprecationWarning)
        return _validate(_decode(data), n_features, n_classes)


def _validate(text: str, n_features: int, n_classes: int) -> str:
    first = text.find("\nTree=")
    if first < 0:
        if text.startswith("tree\n"):
            raise _fail("LightGBM text model has no trees")
        raise _fail("not a LightGBM text model (expected the first line 'tree')")
    header = _check_header(text[:first].split("\n"), n_features, n_classes)
    start = first + 1
    sizes_s = header["tree_sizes"]
    if not _INT_LIST.fullmatch(sizes_s) or not sizes_s:
        raise _fail("LightGBM header: tree_sizes is not a list of integers")
    sizes = [int(t) for t in sizes_s.split(" ")]
    if len(sizes) > MAX_TREES:
        raise _fail(f"LightGBM model has {len(sizes)} trees, more than the limit of {MAX_TREES}")
    if len(sizes) % n_classes:
        raise _fail(f"LightGBM model has {len(sizes)} trees, not a multiple of the {n_classes} classes")
    pos = start
    total_leaves = 0
    for i, size in enumerate(sizes):
        head = f"Tree={i}\n"
        if size <= len(head) + 3 or pos + size > len(text):
            raise _fail(
                f"LightGBM header: tree_sizes[{i}] = {size} does not fit the text "
                f"({len(text) - pos} characters left)"
            )
        block = text[pos : pos + size]
        if not block.startswith(head):
            raise _fail(
                f"tree {i}: tree_sizes do not match the trees (expected {head.strip()!r} at "
                f"offset {pos}, found {block[:12]!r})"
            )
        if not block.endswith("\n\n\n") or "\n\n" in block[:-3]:
            raise _fail(f"tree {i}: tree_sizes[{i}] = {size} does not end the tree where its text ends")
        total_leaves += _check_tree(block[len(head) : -3], i, n_features)
        if total_leaves > MAX_TOTAL_LEAVES:
            raise _fail(f"LightGBM model has more than {MAX_TOTAL_LEAVES} leaves")
        pos += size
    _check_tail(text[pos:])
    return text


def safe_loaded_params(params: dict[str, Any]) -> dict[str, Any]:
    """A loaded booster's parameters without those that name files or other machines (kept
    empty by the validation anyway; dropped so that ``refit`` can never act on them)."""
    drop = set(_FIXED_PARAMS) - {
        "boosting",
        "objective",
        "num_class",
        "tree_learner",
        "linear_tree",
        "device_type",
    }
    drop |= {"local_listen_port", "time_out", "machine_list_file", "gpu_platform_id", "gpu_device_id"}
    return {k: v for k, v in params.items() if k not in drop}
