"""Model files: a fitted user model with the feature-schema version and its training metadata.

Layout (one file)::

    ADAPTIVE-HRI-MODEL 2\\n
    {"schema_version": "1.0", "model": "lgbm", "params": {...}, "metadata": {...},
     "payload_format": "lightgbm-text", "payload_size": 13406447, "payload_sha256": "..."}\\n
    <payload bytes>

The first line identifies the file and its format version (:data:`FORMAT_VERSION`), the second
is a JSON header (readable with ``head -2``), the rest is the model itself:

* ``lightgbm-text`` - LightGBM's own text model format (the booster's model string), checked
  completely by :mod:`framework.learning.user_models.lgbm_text` before LightGBM parses it (LightGBM's
  parser trusts its input: edited files made it loop, crash or read out of bounds);
* ``hri-state`` - every other built-in model as plain data (:mod:`framework.learning.user_models.state`):
  parameters, numeric arrays and scikit-learn trees whose structure is checked; reading it
  builds only data, it never runs code named by the file;
* ``joblib`` - a pickle: only for a third-party model whose fitted state is not plain data,
  and every ``joblib`` payload of format-1 files (adaptive-hri before this format). **Loading a
  pickle can run arbitrary code**, and no allow-list over pickle is safe, so such a file is
  refused unless the caller passes ``trust=True`` (``--trust-model`` on the command line:
  "this file can run arbitrary code; only for files you made"). Convert a trusted old file once
  with ``hri convert-model OLD --out NEW --trust-model``.

Format-1 files (``ADAPTIVE-HRI-MODEL 1``) are still read: their ``lightgbm-text`` payloads like
format-2 ones, their pickles only with trust. A payload whose size or SHA-256 does not match
the header is refused (a pickle with trust excepted, as before).

Any problem (not a model file, truncated, corrupt, a crafted payload, wrong feature-schema
version, a model name nobody registered, a model that does not predict probabilities) raises
:class:`~framework.core.errors.ModelFileError` with one line naming the file and what was
expected, never a traceback.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import pickle
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import joblib
import numpy as np

from framework.core.errors import ModelFileError, PickledModelRefused
from framework.core.files import atomic_write
from framework.interaction.features import FEATURE_SCHEMA_VERSION, LABELS, MODEL_INPUT_NAMES
from framework.learning.user_models.base import USER_MODELS, ParamError, UserModel, checked_proba
from framework.learning.user_models.lgbm_text import LightGBMTextError
from framework.learning.user_models.state import FORMAT, NotData, StateError, decode_model, encode_model

log = logging.getLogger(__name__)

#: Current format version, written by :func:`save_model`.
FORMAT_VERSION = 2
MAGIC = b"ADAPTIVE-HRI-MODEL 2\n"
#: Every format version this version reads, with its first line and its payload formats.
MAGICS = {1: b"ADAPTIVE-HRI-MODEL 1\n", 2: MAGIC}
PAYLOAD_FORMATS = {1: ("lightgbm-text", "joblib"), 2: ("lightgbm-text", "hri-state", "joblib")}
_MAGIC_PREFIX = b"ADAPTIVE-HRI-MODEL "
#: Largest JSON header accepted (the header is one line).
MAX_HEADER = 1 << 20


@dataclass(frozen=True)
class LoadedModel:
    """A fitted model and what its file says about it."""

    model: UserModel
    metadata: dict[str, Any] = field(default_factory=dict)
    header: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def _jsonable(value: Any) -> Any:
    """Hyper-parameters and metadata as JSON (numpy scalars and arrays become Python values)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def _payload(model: UserModel, path: Path) -> tuple[str, bytes]:
    """The payload format and bytes of a fitted model (see the module docs)."""
    fmt = model.payload_format
    if fmt == FORMAT:
        try:
            return fmt, encode_model(model)
        except NotData as exc:
            log.warning(
                "%s: %s holds %s; saving it as a pickle, which loads only when trusted (trust=True) "
                "(give the model plain-data state, or _state/_from_state)",
                path,
                type(model).__name__,
                exc,
            )
            fmt = "joblib"
    if fmt == "joblib":
        buf = io.BytesIO()
        joblib.dump(model, buf)
        return fmt, zlib.compress(buf.getvalue(), 6)
    return fmt, model._payload()


def save_model(model: UserModel, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
    """Write a fitted ``model`` with ``metadata`` (dataset, rows, seed, metrics, ...) atomically."""
    path = Path(path)
    if not hasattr(model, "n_features_in_"):
        raise ModelFileError(f"{path}: cannot save an unfitted {type(model).__name__}")
    fmt, payload = _payload(model, path)
    header = {
        "schema_version": FEATURE_SCHEMA_VERSION,
        "model": model.name,
        "class": f"{type(model).__module__}.{type(model).__qualname__}",
        "params": _jsonable(model.get_params(deep=False)),
        "inputs": list(MODEL_INPUT_NAMES),
        "labels": list(LABELS),
        "n_features": int(model.n_features_in_),
        "payload_format": fmt,
        "payload_size": len(payload),
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
        "metadata": _jsonable(metadata or {}),
    }
    head = json.dumps(header, sort_keys=True, separators=(",", ":")).encode("utf-8")
    return atomic_write(path, MAGIC + head + b"\n" + payload, fsync=False)


def read_header(path: str | Path) -> dict[str, Any]:
    """The JSON header of a model file (cheap: the payload is not read)."""
    _, header, _ = _read(Path(path), payload=False)
    return header


def format_version(path: str | Path) -> int:
    """The format version of a model file (1 or 2; see the module docs)."""
    version, _, _ = _read(Path(path), payload=False)
    return version


def _read(path: Path, *, payload: bool = True) -> tuple[int, dict[str, Any], bytes]:
    try:
        with path.open("rb") as fh:
            magic = fh.readline(len(MAGIC) + 8)
            version = next((v for v, m in MAGICS.items() if magic == m), None)
            if version is None:
                if magic.startswith(_MAGIC_PREFIX):
                    shown = magic[len(_MAGIC_PREFIX) :].strip()[:12].decode("ascii", "replace")
                    raise ModelFileError(
                        f"{path}: model file format {shown!r} is not supported (this "
                        f"version of adaptive-hri reads formats "
                        f"{', '.join(map(str, MAGICS))}); upgrade adaptive-hri or "
                        "re-train the model with 'hri train'"
                    )
                raise ModelFileError(
                    f"{path}: not an adaptive-hri model file (expected it to start "
                    f"with {MAGIC.decode().strip()!r}; train one with 'hri train')"
                )
            line = fh.readline(MAX_HEADER + 1)
            body = fh.read() if payload else b""
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except IsADirectoryError:
        raise ModelFileError(f"{path}: is a directory, expected a model file") from None
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read model file: {exc.strerror or exc}") from None
    if not line.endswith(b"\n"):
        raise ModelFileError(f"{path}: truncated or corrupt model file (the JSON header line is incomplete)")
    try:
        header = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ModelFileError(
            f"{path}: corrupt model file header (expected JSON: "
            f"{type(exc).__name__ if isinstance(exc, RecursionError) else exc})"
        ) from None
    if not isinstance(header, dict):
        raise ModelFileError(f"{path}: corrupt model file header (expected a JSON object)")
    for key in ("schema_version", "model", "params", "payload_format", "payload_size", "payload_sha256"):
        if key not in header:
            raise ModelFileError(f"{path}: corrupt model file header (missing {key!r})")
    if not isinstance(header["params"], dict) or not isinstance(header.get("metadata", {}), dict):
        raise ModelFileError(f"{path}: corrupt model file header (params and metadata must be objects)")
    return version, header, body


def load_model(path: str | Path, *, trust: bool = False) -> LoadedModel:
    """Read a model file written by :func:`save_model` (see the module docs on safety).

    ``trust=True`` also loads pickled payloads: only for files you made yourself."""
    path = Path(path)
    version, header, payload = _read(path)
    schema = header["schema_version"]
    if schema != FEATURE_SCHEMA_VERSION:
        raise ModelFileError(
            f"{path}: model was trained on feature schema {str(schema)[:20]}, this "
            f"version of adaptive-hri uses {FEATURE_SCHEMA_VERSION}; retrain it with "
            "'hri train'"
        )
    name = str(header["model"])
    if name not in USER_MODELS:
        raise ModelFileError(
            f"{path}: model {name[:40]!r} is not a registered user model (known: "
            f"{', '.join(USER_MODELS)}); load the plugin that defines it first"
        )
    cls = USER_MODELS.get(name)
    fmt = str(header["payload_format"])
    known = PAYLOAD_FORMATS[version] + ((cls.payload_format,) if version >= 2 else ())
    if fmt not in known:
        raise ModelFileError(
            f"{path}: payload format {fmt[:40]!r} is not one of format {version}'s "
            f"({', '.join(dict.fromkeys(known))})"
        )
    if fmt == "joblib" and not trust:
        raise PickledModelRefused(str(path), version)
    intact = (
        len(payload) == header["payload_size"]
        and hashlib.sha256(payload).hexdigest() == header["payload_sha256"]
    )
    n_features = len(MODEL_INPUT_NAMES)
    if header.get("n_features", n_features) != n_features:
        raise ModelFileError(
            f"{path}: model takes {str(header.get('n_features'))[:20]} inputs, expected {n_features}"
        )
    if not intact and fmt != "joblib":
        raise ModelFileError(
            f"{path}: truncated or corrupt model file (header promises "
            f"{str(header['payload_size'])[:20]} payload bytes with checksum "
            f"{str(header['payload_sha256'])[:12]}..., found {len(payload)} bytes that "
            "do not match)"
        )
    model: Any
    try:
        if fmt == "joblib":  # trusted: the caller said it made this file
            model = joblib.load(io.BytesIO(zlib.decompress(payload)))
        elif fmt == FORMAT:
            model = decode_model(payload, n_features=n_features)
        elif fmt == cls.payload_format:
            model = cls._restore(payload, dict(header["params"]), n_features)
        else:
            raise ModelFileError(
                f"{path}: payload format {fmt!r} does not match model {name!r} "
                f"(expected {cls.payload_format!r})"
            )
    except ModelFileError:
        raise
    except (StateError, LightGBMTextError, ParamError) as exc:
        raise ModelFileError(f"{path}: invalid model file, refused: {exc}") from None
    except (
        zlib.error,
        pickle.UnpicklingError,
        EOFError,
        ValueError,
        TypeError,
        KeyError,
        AttributeError,
        IndexError,
        ImportError,
        UnicodeDecodeError,
        MemoryError,
        RecursionError,
    ) as exc:
        raise ModelFileError(
            f"{path}: corrupt model file (cannot decode its {fmt} payload: "
            f"{type(exc).__name__}: {str(exc)[:200]})"
        ) from None
    except Exception as exc:  # noqa: BLE001 - e.g. lightgbm.basic.LightGBMError
        raise ModelFileError(f"{path}: corrupt model file ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(model, UserModel) or not hasattr(model, "n_features_in_"):
        raise ModelFileError(f"{path}: the payload is a {type(model).__name__}, expected a fitted user model")
    if model.name != name:
        raise ModelFileError(f"{path}: header says model {name!r} but the payload is a {model.name!r} model")
    if int(model.n_features_in_) != n_features:
        raise ModelFileError(f"{path}: model takes {model.n_features_in_} inputs, expected {n_features}")
    if fmt != "joblib":
        _probe(model, path)
    return LoadedModel(model=model, metadata=dict(header.get("metadata", {})), header=header, path=path)


def _probe(model: UserModel, path: Path) -> None:
    """Predict a few rows: a model that does not give probabilities is refused at load."""
    if not getattr(model, "probe_on_load", True):
        return
    rows = np.zeros((3, len(MODEL_INPUT_NAMES)))
    rows[1] = 1.0
    rows[2, -1] = 13.0
    try:
        checked_proba(model.predict_proba(rows), len(rows), model.name)
    except ValueError as exc:
        raise ModelFileError(f"{path}: invalid model file, refused: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - e.g. a scikit-learn version that lacks an attribute
        raise ModelFileError(
            f"{path}: the model does not predict ({type(exc).__name__}: "
            f"{str(exc)[:200]}); it may need another scikit-learn version "
            "(re-train it with 'hri train')"
        ) from None


def convert_model(src: str | Path, dst: str | Path, *, trust: bool = False) -> Path:
    """Read ``src`` (``trust``: also a pickle) and write it in the current format to ``dst``."""
    loaded = load_model(src, trust=trust)
    return save_model(loaded.model, dst, loaded.metadata)
