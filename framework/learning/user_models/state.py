"""Fitted user models as plain data: the ``hri-state`` payload of model files.

Pickle cannot be made safe (an allow-list of modules over pickle was bypassed four ways through
callables reachable from allowed modules), so every built-in model is stored as data that is
only ever *read*, never executed:

* the payload is zlib-compressed; decompressed it is one line of JSON (the *document*), a
  newline, and the raw little-endian bytes of the arrays the document refers to;
* the document is JSON values plus tagged objects, each a JSON object with exactly one key
  starting with ``$``:

  ==================  ==========================================================================
  ``$array``          index of a numeric array (dtype from :data:`DTYPES`, shape) in ``arrays``
  ``$scalar``         a NumPy scalar, stored as a 0-d array (so ``np.int64`` stays ``np.int64``)
  ``$tuple``          a tuple
  ``$tree``           a scikit-learn ``Tree``: its node arrays (``children_left/right``,
                      ``feature``, ``threshold``, ``impurity``, ``n_node_samples``, ...) and
                      ``value``, checked by :func:`check_tree` before scikit-learn sees them
  ``$estimator``      a scikit-learn estimator of an allowed class (:data:`ESTIMATORS`) and its
                      attributes (constructor parameters and fitted attributes, as data)
  ``$knn``            a k-NN classifier: its parameters, training matrix and labels; rebuilt
                      by fitting (``fit`` is deterministic, so the neighbours are the same)
  ``$generator``      a NumPy ``Generator`` (PCG64) and its bit-generator state
  ``$model``          a nested user model (e.g. a member of a voting ensemble)
  ==================  ==========================================================================

Reading builds only what the tags name: NumPy arrays from bytes (``np.frombuffer``, never
``allow_pickle``), scikit-learn estimators of the allowed classes with their attributes set as
data, trees whose structure was checked, registered user models. Nothing in a file names a
function or a class to import.

Why the trees are checked: scikit-learn's ``Tree.__setstate__`` takes node arrays as they are
and its prediction walks them without bounds checks, so a child index out of range reads out of
bounds (a segfault, tried). :func:`check_tree` therefore accepts a tree only if it has the
expected inputs and classes, every child index is in range, leaves are ``-1/-1``, every node
is reached exactly once from the root (no loop, no shared node; checked by pointer jumping),
its recorded ``max_depth`` is its depth, features are < the number of inputs, and every number
is finite.

Limits: :data:`MAX_STATE_BYTES` decompressed, :data:`MAX_DOCUMENT_BYTES` of JSON, nesting depth
:data:`MAX_DEPTH`, :data:`MAX_TREE_NODES` nodes per tree. Every problem raises
:class:`StateError` (a ``ValueError``) with one line; the model-file loader adds the file name.
"""

from __future__ import annotations

import json
import math
import zlib
from typing import Any

import numpy as np
import sklearn
from sklearn.base import BaseEstimator
from sklearn.ensemble import AdaBoostClassifier, RandomForestClassifier
from sklearn.neighbors import KNeighborsClassifier
from sklearn.tree import DecisionTreeClassifier
from sklearn.tree._tree import NODE_DTYPE, Tree

from framework.learning.user_models.base import USER_MODELS, UserModel, set_attributes

#: The payload format name in model-file headers.
FORMAT = "hri-state"
#: Version of the document layout (in the document, checked on reading).
LAYOUT = 1
#: Largest decompressed payload accepted (the paper's Random Forest is ~0.5 GB).
MAX_STATE_BYTES = 4 << 30
#: Largest JSON document (the part before the array bytes).
MAX_DOCUMENT_BYTES = 64 << 20
#: Deepest nesting of JSON values and tags.
MAX_DEPTH = 40
#: Most nodes of one scikit-learn tree.
MAX_TREE_NODES = 50_000_000
#: Array dtypes a file may contain (little-endian numbers and booleans only).
DTYPES = frozenset({"|b1", "|i1", "|u1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8", "<f4", "<f8"})
#: Most dimensions of one array.
MAX_NDIM = 4

_TREE_FIELDS = (
    "left_child",
    "right_child",
    "feature",
    "threshold",
    "impurity",
    "n_node_samples",
    "weighted_n_node_samples",
    "missing_go_to_left",
)
_TREE_LEAF = -1
_TREE_UNDEFINED = -2


class StateError(ValueError):
    """A payload that is not a well-formed, safe model state (one-line message)."""


def _estimators() -> dict[str, type]:
    return {c.__name__: c for c in (DecisionTreeClassifier, RandomForestClassifier, AdaBoostClassifier)}


#: scikit-learn estimator classes a file may contain (by class name); k-NN has its own tag.
ESTIMATORS = ("DecisionTreeClassifier", "RandomForestClassifier", "AdaBoostClassifier")


class NotData(TypeError):
    """A value the ``hri-state`` format cannot store (the model is saved otherwise)."""


# -- writing ---------------------------------------------------------------------------------
class _Writer:
    def __init__(self) -> None:
        self.arrays: list[np.ndarray] = []

    def array(self, value: np.ndarray) -> int:
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf" or arr.dtype.fields is not None:
            raise NotData(f"array of dtype {arr.dtype} is not plain numbers")
        le = arr.dtype.newbyteorder("<") if arr.dtype.itemsize > 1 else arr.dtype
        arr = np.array(arr, dtype=le, order="C")  # (ascontiguousarray would make 0-d arrays 1-d)
        if arr.dtype.str not in DTYPES or arr.ndim > MAX_NDIM:
            raise NotData(f"array of dtype {arr.dtype.str} and {arr.ndim} dimensions is not storable")
        self.arrays.append(arr)
        return len(self.arrays) - 1

    def value(self, v: Any, depth: int = 0) -> Any:
        if depth > MAX_DEPTH:
            raise NotData("nested too deeply")
        if v is None or isinstance(v, bool | str):
            return v
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        if isinstance(v, float):
            if not math.isfinite(v):
                return {"$scalar": self.array(np.array(v))}  # JSON has no NaN/inf: keep the bits
            return v
        if isinstance(v, np.ndarray):
            return {"$array": self.array(v)}
        if isinstance(v, np.generic):
            return {"$scalar": self.array(np.asarray(v))}
        if isinstance(v, tuple):
            return {"$tuple": [self.value(x, depth + 1) for x in v]}
        if isinstance(v, list):
            return [self.value(x, depth + 1) for x in v]
        if isinstance(v, dict):
            out = {}
            for k, x in v.items():
                if not isinstance(k, str) or k.startswith("$"):
                    raise NotData(f"dict key {k!r} is not storable")
                out[k] = self.value(x, depth + 1)
            return out
        if isinstance(v, Tree):
            return {"$tree": self.tree(v, depth)}
        if isinstance(v, np.random.Generator):
            state = v.bit_generator.state
            if state.get("bit_generator") != "PCG64":
                raise NotData(f"random generator {state.get('bit_generator')} is not storable")
            return {"$generator": self.value(state, depth + 1)}
        if isinstance(v, UserModel):
            return {"$model": model_state(v, self, depth + 1)}
        if type(v) is KNeighborsClassifier:
            params = v.get_params(deep=False)
            return {
                "$knn": {
                    "params": self.value(params, depth + 1),
                    "X": self.value(np.asarray(v._fit_X), depth + 1),
                    "y": self.value(np.asarray(v.classes_)[np.asarray(v._y)], depth + 1),
                }
            }
        if (
            isinstance(v, BaseEstimator)
            and type(v).__name__ in ESTIMATORS
            and _estimators().get(type(v).__name__) is type(v)
        ):
            attrs = {k: x for k, x in vars(v).items() if not k.startswith("__")}
            return {"$estimator": {"class": type(v).__name__, "attrs": self.value(attrs, depth + 1)}}
        raise NotData(f"a {type(v).__module__}.{type(v).__qualname__} is not plain data")

    def tree(self, tree: Any, depth: int) -> dict[str, Any]:
        state = tree.__getstate__()
        nodes = state["nodes"]
        return {
            "n_features": int(tree.n_features),
            "n_classes": [int(c) for c in tree.n_classes],
            "n_outputs": int(tree.n_outputs),
            "max_depth": int(state["max_depth"]),
            "node_count": int(state["node_count"]),
            "nodes": {f: {"$array": self.array(np.ascontiguousarray(nodes[f]))} for f in nodes.dtype.names},
            "value": {"$array": self.array(state["values"])},
        }


def model_state(model: Any, writer: _Writer, depth: int = 0) -> dict[str, Any]:
    """One user model as a document fragment: name, parameters, fitted state."""
    return {
        "name": model.name,
        "params": writer.value(model.get_params(deep=False), depth + 1),
        "state": writer.value(model._state(), depth + 1),
    }


def encode_model(model: Any) -> bytes:
    """The ``hri-state`` payload of a fitted user model; :class:`NotData` if some part of it is
    not plain data (a third-party model holding other objects)."""
    writer = _Writer()
    doc = {"layout": LAYOUT, "sklearn": sklearn.__version__, "model": model_state(model, writer)}
    doc["arrays"] = [{"dtype": a.dtype.str, "shape": list(a.shape)} for a in writer.arrays]
    try:
        head = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("ascii")
    except (TypeError, ValueError) as exc:
        raise NotData(str(exc)) from None
    raw = b"".join([head, b"\n"] + [a.tobytes() for a in writer.arrays])
    return zlib.compress(raw, 6)


# -- reading ---------------------------------------------------------------------------------
def _fail(msg: str) -> StateError:
    return StateError(msg)


def _reject_constant(name: str) -> Any:
    raise _fail(f"the state document contains {name}, which JSON does not allow")


def _decompress(payload: bytes, limit: int) -> bytes:
    d = zlib.decompressobj()
    try:
        raw = d.decompress(payload, limit + 1)
    except zlib.error as exc:
        raise _fail(f"the state is not zlib data ({exc})") from None
    if len(raw) > limit or d.unconsumed_tail:
        raise _fail(f"the state decompresses to more than the limit of {limit} bytes")
    if not d.eof:
        raise _fail("the state is truncated (the compressed stream does not end)")
    if d.unused_data:
        raise _fail(f"{len(d.unused_data)} bytes follow the compressed state")
    return raw


class _Reader:
    def __init__(self, arrays: list[np.ndarray], n_features: int) -> None:
        self.arrays = arrays
        self.n_features = n_features
        self.used: set[int] = set()

    def array(self, ref: Any, what: str) -> np.ndarray:
        if isinstance(ref, bool) or not isinstance(ref, int) or not 0 <= ref < len(self.arrays):
            raise _fail(f"{what}: array reference {ref!r} is out of range")
        if ref in self.used:
            raise _fail(f"{what}: array {ref} is used twice")
        self.used.add(ref)
        return self.arrays[ref]

    def value(self, v: Any, what: str, depth: int = 0) -> Any:
        if depth > MAX_DEPTH:
            raise _fail(f"{what}: nested more than {MAX_DEPTH} levels")
        if v is None or isinstance(v, bool | int | float | str):
            return v
        if isinstance(v, list):
            return [self.value(x, f"{what}[{i}]", depth + 1) for i, x in enumerate(v)]
        if not isinstance(v, dict):
            raise _fail(f"{what}: unexpected {type(v).__name__}")
        tags = [k for k in v if k.startswith("$")]
        if not tags:
            return {k: self.value(x, f"{what}.{k}", depth + 1) for k, x in v.items()}
        if len(v) != 1:
            raise _fail(f"{what}: a tagged value must have exactly one key, got {sorted(v)[:4]}")
        tag, body = tags[0], v[tags[0]]
        if tag == "$array":
            return self.array(body, what)
        if tag == "$scalar":
            arr = self.array(body, what)
            if arr.ndim != 0:
                raise _fail(f"{what}: a scalar must be a 0-d array, got shape {arr.shape}")
            return arr[()]
        if tag == "$tuple":
            if not isinstance(body, list):
                raise _fail(f"{what}: $tuple must hold a list")
            return tuple(self.value(x, f"{what}[{i}]", depth + 1) for i, x in enumerate(body))
        if tag == "$tree":
            return self.tree(body, what)
        if tag == "$generator":
            return self.generator(self.value(body, what, depth + 1), what)
        if tag == "$knn":
            return self.knn(body, what, depth)
        if tag == "$estimator":
            return self.estimator(body, what, depth)
        if tag == "$model":
            return self.model(body, what, depth)
        raise _fail(f"{what}: unknown tag {tag[:40]!r}")

    # -- tagged objects -----------------------------------------------------------------
    def fields(self, body: Any, keys: set[str], what: str) -> dict[str, Any]:
        if not isinstance(body, dict) or set(body) != keys:
            got = sorted(body) if isinstance(body, dict) else type(body).__name__
            raise _fail(f"{what}: expected the keys {sorted(keys)}, got {got}")
        return body

    def generator(self, state: Any, what: str) -> np.random.Generator:
        ok = (
            isinstance(state, dict)
            and state.get("bit_generator") == "PCG64"
            and set(state) == {"bit_generator", "state", "has_uint32", "uinteger"}
            and isinstance(state["state"], dict)
            and set(state["state"]) == {"state", "inc"}
            and all(_uint(state["state"][k], 128) for k in ("state", "inc"))
            and state["has_uint32"] in (0, 1)
            and _uint(state["uinteger"], 32)
        )
        if not ok:
            raise _fail(f"{what}: not a PCG64 random generator state")
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = state
        return rng

    def tree(self, body: Any, what: str) -> Any:
        body = self.fields(
            body, {"n_features", "n_classes", "n_outputs", "max_depth", "node_count", "nodes", "value"}, what
        )
        nodes = body["nodes"]
        if (
            not isinstance(nodes, dict)
            or not set(nodes) <= set(_TREE_FIELDS)
            or not set(_TREE_FIELDS[:7]) <= set(nodes)
        ):
            raise _fail(f"{what}: tree nodes must have the fields {', '.join(_TREE_FIELDS)}")
        arrays = {f: self.value(ref, f"{what}.{f}") for f, ref in nodes.items()}
        value = self.value(body["value"], f"{what}.value")
        return build_tree(body, arrays, value, self.n_features, what)

    def knn(self, body: Any, what: str, depth: int) -> Any:
        body = self.fields(body, {"params", "X", "y"}, what)
        params = self.value(body["params"], f"{what}.params", depth + 1)
        X = self.value(body["X"], f"{what}.X", depth + 1)
        y = self.value(body["y"], f"{what}.y", depth + 1)
        allowed = {
            "n_neighbors",
            "radius",
            "algorithm",
            "leaf_size",
            "metric",
            "metric_params",
            "p",
            "n_jobs",
            "weights",
        }
        if not isinstance(params, dict) or not set(params) <= allowed:
            raise _fail(f"{what}: k-NN parameters must be among {', '.join(sorted(allowed))}")
        if not all(v is None or isinstance(v, bool | int | float | str) for v in params.values()):
            raise _fail(f"{what}: k-NN parameters must be plain values")
        if (
            not isinstance(X, np.ndarray)
            or X.ndim != 2
            or X.shape[1] != self.n_features
            or X.dtype.kind != "f"
            or not np.all(np.isfinite(X))
        ):
            raise _fail(f"{what}: k-NN training matrix must be finite floats with {self.n_features} columns")
        if (
            not isinstance(y, np.ndarray)
            or y.shape != (X.shape[0],)
            or y.dtype.kind not in "iu"
            or (y.size and (y.min() < 0 or y.max() > 2))
        ):
            raise _fail(f"{what}: k-NN labels must be one label index (0..2) per training row")
        k = params.get("n_neighbors")
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= max(1, X.shape[0]):
            raise _fail(f"{what}: k-NN n_neighbors must be 1..{X.shape[0]} (the training rows)")
        if params.get("n_jobs") not in (None, 1):
            params["n_jobs"] = None  # prediction runs in this process's threads: never more
        try:
            return KNeighborsClassifier(**params).fit(X, y)
        except (TypeError, ValueError) as exc:
            raise _fail(f"{what}: cannot rebuild the k-NN classifier ({exc})") from None

    def estimator(self, body: Any, what: str, depth: int) -> Any:
        body = self.fields(body, {"class", "attrs"}, what)
        return _estimator(self, body, what, depth)

    def model(self, body: Any, what: str, depth: int) -> Any:
        body = self.fields(body, {"name", "params", "state"}, what)
        name = body["name"]
        if not isinstance(name, str) or name not in USER_MODELS:
            raise _fail(f"{what}: user model {str(name)[:40]!r} is not registered")
        cls = USER_MODELS.get(name)
        params = self.value(body["params"], f"{what}.params", depth + 1)
        if not isinstance(params, dict):
            raise _fail(f"{what}: parameters must be an object")
        state = self.value(body["state"], f"{what}.state", depth + 1)
        if not isinstance(state, dict):
            raise _fail(f"{what}: state must be an object")
        return cls._from_state(params, state, self.n_features)


def _uint(v: Any, bits: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < (1 << bits)


def build_tree(body: dict[str, Any], arrays: dict[str, Any], value: Any, n_features: int, what: str) -> Any:
    """A scikit-learn ``Tree`` from checked node arrays (see the module docs)."""
    nf, ncls, nout = body["n_features"], body["n_classes"], body["n_outputs"]
    if nf != n_features:
        raise _fail(f"{what}: tree has {nf!r} inputs, expected {n_features}")
    if nout != 1 or not isinstance(ncls, list) or len(ncls) != 1 or ncls[0] not in (1, 2, 3):
        raise _fail(f"{what}: tree must have one output of 1..3 classes, got {nout!r} / {ncls!r}")
    n = body["node_count"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_TREE_NODES:
        raise _fail(f"{what}: node_count {n!r} is not in 1..{MAX_TREE_NODES}")
    kinds = {
        "left_child": "i",
        "right_child": "i",
        "feature": "i",
        "threshold": "f",
        "impurity": "f",
        "n_node_samples": "i",
        "weighted_n_node_samples": "f",
        "missing_go_to_left": "u",
    }
    for f, arr in arrays.items():
        if not isinstance(arr, np.ndarray) or arr.shape != (n,) or arr.dtype.kind != kinds[f]:
            raise _fail(f"{what}: {f} must be {n} values of kind {kinds[f]!r}")
    if not isinstance(value, np.ndarray) or value.shape != (n, 1, ncls[0]) or value.dtype != np.float64:
        raise _fail(f"{what}: value must be float64 of shape ({n}, 1, {ncls[0]})")
    for f in ("threshold", "impurity", "weighted_n_node_samples"):
        if not np.all(np.isfinite(arrays[f])):
            raise _fail(f"{what}: {f} has a value that is not finite")
    if not np.all(np.isfinite(value)) or np.any(value < 0):
        raise _fail(f"{what}: value has a negative or non-finite entry")
    if np.any(arrays["n_node_samples"] < 0):
        raise _fail(f"{what}: n_node_samples has a negative entry")
    if "missing_go_to_left" in arrays and np.any(arrays["missing_go_to_left"] > 1):
        raise _fail(f"{what}: missing_go_to_left must be 0 or 1")
    left, right, feature = arrays["left_child"], arrays["right_child"], arrays["feature"]
    depth = check_tree(
        left.astype(np.int64), right.astype(np.int64), feature.astype(np.int64), n_features, what
    )
    if body["max_depth"] != depth:
        raise _fail(f"{what}: max_depth is {body['max_depth']!r}, the tree's depth is {depth}")
    names = NODE_DTYPE.names if hasattr(NODE_DTYPE, "names") else np.dtype(NODE_DTYPE).names
    node_dtype = np.dtype(NODE_DTYPE)
    nodes = np.zeros(n, dtype=node_dtype)
    for f in names:
        if f in arrays:
            nodes[f] = arrays[f]
        elif f != "missing_go_to_left":
            raise _fail(f"{what}: this scikit-learn needs the node field {f!r}, which the file lacks")
    tree = Tree(n_features, np.array(ncls, dtype=np.intp), 1)
    try:
        tree.__setstate__(
            {"max_depth": depth, "node_count": n, "nodes": nodes, "values": np.ascontiguousarray(value)}
        )
    except (ValueError, TypeError, KeyError) as exc:
        raise _fail(f"{what}: scikit-learn refused the tree ({exc})") from None
    return tree


def check_tree(left: np.ndarray, right: np.ndarray, feature: np.ndarray, n_features: int, what: str) -> int:
    """Check a scikit-learn tree's structure; returns its depth (see the module docs)."""
    n = left.shape[0]
    leaf = left == _TREE_LEAF
    if np.any(leaf != (right == _TREE_LEAF)):
        i = int(np.flatnonzero(leaf != (right == _TREE_LEAF))[0])
        raise _fail(f"{what}: node {i} has one child (left {int(left[i])}, right {int(right[i])})")
    inner = ~leaf
    for name, child in (("children_left", left), ("children_right", right)):
        bad = np.flatnonzero(inner & ((child < 1) | (child >= n)))
        if bad.size:
            i = int(bad[0])
            raise _fail(f"{what}: {name}[{i}] = {int(child[i])} is out of range (1..{n - 1})")
    bad = np.flatnonzero(inner & ((feature < 0) | (feature >= n_features)))
    if bad.size:
        i = int(bad[0])
        raise _fail(f"{what}: feature[{i}] = {int(feature[i])}, expected 0..{n_features - 1}")
    children = np.concatenate([left[inner], right[inner]])
    parents = np.concatenate([np.flatnonzero(inner), np.flatnonzero(inner)])
    count = np.bincount(children, minlength=n)
    if count[0]:
        raise _fail(f"{what}: the root (node 0) is a child (the children form a loop)")
    bad = np.flatnonzero(count[1:] != 1)
    if bad.size:
        i = int(bad[0]) + 1
        raise _fail(f"{what}: node {i} is reached {int(count[i])} times, expected once")
    parent = np.zeros(n, dtype=np.int64)
    parent[children] = parents
    dist = (np.arange(n) != 0).astype(np.int64)
    up = parent
    for _ in range(max(1, int(n).bit_length())):
        dist = dist + np.where(up != 0, dist[up], 0)
        up = up[up]
    if np.any(up != 0):
        i = int(np.flatnonzero(up != 0)[0])
        raise _fail(f"{what}: node {i} is not reachable from the root (the children form a loop)")
    return int(dist.max()) if n else 0


def decode_model(payload: bytes, *, n_features: int, max_bytes: int | None = None) -> Any:
    """The fitted user model stored in an ``hri-state`` payload (see the module docs)."""
    raw = _decompress(payload, MAX_STATE_BYTES if max_bytes is None else max_bytes)
    nl = raw.find(b"\n", 0, MAX_DOCUMENT_BYTES + 1)
    if nl < 0:
        raise _fail(f"the state document is missing or longer than the limit of {MAX_DOCUMENT_BYTES} bytes")
    try:
        doc = json.loads(raw[:nl].decode("ascii"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(f"the state document is not JSON ({exc})") from None
    except RecursionError:
        raise _fail("the state document is nested too deeply") from None
    if not isinstance(doc, dict) or set(doc) != {"layout", "sklearn", "model", "arrays"}:
        raise _fail("the state document must have the keys arrays, layout, model, sklearn")
    if doc["layout"] != LAYOUT:
        raise _fail(f"state layout {doc['layout']!r} is not supported (this version reads {LAYOUT})")
    specs = doc["arrays"]
    if not isinstance(specs, list):
        raise _fail("the state's array list is not a list")
    arrays: list[np.ndarray] = []
    offset = nl + 1
    for i, spec in enumerate(specs):
        if (
            not isinstance(spec, dict)
            or set(spec) != {"dtype", "shape"}
            or spec["dtype"] not in DTYPES
            or not isinstance(spec["shape"], list)
            or len(spec["shape"]) > MAX_NDIM
            or not all(_uint(d, 40) for d in spec["shape"])
        ):
            raise _fail(
                f"array {i}: needs a dtype among {', '.join(sorted(DTYPES))} and a shape of "
                f"at most {MAX_NDIM} sizes"
            )
        dtype = np.dtype(spec["dtype"])
        count = math.prod(spec["shape"])
        nbytes = count * dtype.itemsize
        if offset + nbytes > len(raw):
            raise _fail(f"array {i}: {nbytes} bytes promised, {len(raw) - offset} left in the state")
        arr = np.frombuffer(raw, dtype=dtype, count=count, offset=offset).reshape(spec["shape"])
        arrays.append(arr.astype(dtype.newbyteorder("=") if dtype.itemsize > 1 else dtype, copy=True))
        offset += nbytes
    if offset != len(raw):
        raise _fail(f"{len(raw) - offset} bytes of the state belong to no array")
    reader = _Reader(arrays, n_features)
    try:
        model = reader.value({"$model": doc["model"]}, "model")
    except RecursionError:
        raise _fail("the state is nested too deeply") from None
    if len(reader.used) != len(arrays):
        raise _fail(f"{len(arrays) - len(reader.used)} arrays of the state are not used")
    return model


def _estimator(reader: _Reader, body: dict[str, Any], what: str, depth: int) -> Any:
    name, attrs = body["class"], body["attrs"]
    classes = _estimators()
    if not isinstance(name, str) or name not in classes:
        raise _fail(f"{what}: estimator {str(name)[:40]!r} is not allowed (allowed: {', '.join(ESTIMATORS)})")
    values = reader.value(attrs, f"{what}.attrs", depth + 1)
    est = classes[name]()
    try:
        set_attributes(est, values, f"{what} ({name})")
    except ValueError as exc:
        raise _fail(str(exc)) from None
    nfi = getattr(est, "n_features_in_", None)
    fitted = any(k.endswith("_") and not k.startswith("_") for k in vars(est))
    if fitted and nfi != reader.n_features:  # an unfitted template (RF's estimator) has none
        raise _fail(f"{what}: {name} takes {nfi!r} inputs, expected {reader.n_features}")
    n_jobs = getattr(est, "n_jobs", None)
    if n_jobs is not None and (
        isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or not -1 <= n_jobs <= 64
    ):
        raise _fail(f"{what}: n_jobs {n_jobs!r} is not in -1..64")
    for sub in ("estimator_", "estimators_"):
        val = getattr(est, sub, None)
        members = val if isinstance(val, list) else [val] if val is not None else []
        if any(type(m).__name__ not in ESTIMATORS for m in members):
            raise _fail(f"{what}: {name}.{sub} must hold allowed estimators")
    tree = getattr(est, "tree_", None)
    if "tree_" in est.__dict__:
        if not isinstance(tree, Tree):
            raise _fail(f"{what}: {name}.tree_ is not a tree")
    return est
