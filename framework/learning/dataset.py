"""Datasets of labelled samples: the base dataset user models are trained on.

A :class:`Dataset` holds ``X`` (n x 51, float64, columns in :data:`FEATURE_NAMES` order), the
labels ``y`` (``good``/``bad``/``neutral``) and metadata columns (``sim_id``, ``round``,
``persona``, ``individual``, ``seed``). On disk it is a CSV file with a header::

    time_from_last_question,...,after_gaze_looking_on_diagonal,label,meta_sim_id,meta_round,...

Floats are written with a fixed format (:data:`FLOAT_FORMAT`, ``repr``-free), so the same data
always gives the same bytes; files are written atomically (a temporary file next to the target,
then :func:`os.replace`), so a reader never sees half a file. :func:`read_dataset` validates the
header, the column count, every number and every label, and reports the first bad cell as
``FILE:LINE:COL`` (COL is the 1-based column number) with what was expected.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from framework.core.errors import DatasetError
from framework.core.files import atomic_write
from framework.interaction.features import FEATURE_NAMES, FEATURES, LABELS, MODEL_INPUT_NAMES, N_FEATURES

#: Metadata columns (written as ``meta_<name>``) and their types.
META_COLUMNS: tuple[str, ...] = ("sim_id", "round", "persona", "individual", "seed")
META_INT: frozenset[str] = frozenset({"sim_id", "round", "seed"})
LABEL_COLUMN = "label"
HEADER: tuple[str, ...] = FEATURE_NAMES + (LABEL_COLUMN,) + tuple(f"meta_{m}" for m in META_COLUMNS)
#: Fixed float format: 6 decimals is far below the features' resolution (shares of ~100 samples).
FLOAT_FORMAT = "{:.6f}"
_INTEGRAL = frozenset(f.name for f in FEATURES if f.dtype in ("int", "binary", "category"))


def _empty_meta(n: int) -> dict[str, np.ndarray]:
    return {
        m: (np.zeros(n, dtype=np.int64) if m in META_INT else np.full(n, "", dtype=object))
        for m in META_COLUMNS
    }


@dataclass
class Dataset:
    """Labelled samples with metadata; rows are samples."""

    X: np.ndarray
    y: np.ndarray
    meta: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.X = np.asarray(self.X, dtype=np.float64).reshape(-1, N_FEATURES)
        self.y = np.asarray(self.y, dtype=object).reshape(-1)
        n = len(self.X)
        if len(self.y) != n:
            raise ValueError(f"X has {n} rows but y has {len(self.y)}")
        full = _empty_meta(n)
        for k, v in self.meta.items():
            if k not in full:
                raise ValueError(f"unknown meta column {k!r} (known: {', '.join(META_COLUMNS)})")
            arr = np.asarray(v, dtype=np.int64 if k in META_INT else object).reshape(-1)
            if len(arr) != n:
                raise ValueError(f"meta column {k!r} has {len(arr)} rows, expected {n}")
            full[k] = arr
        self.meta = full

    def __len__(self) -> int:
        return len(self.X)

    def model_inputs(self) -> np.ndarray:
        """The 38 columns user models take (state + action), in :data:`MODEL_INPUT_NAMES` order."""
        return self.X[:, : len(MODEL_INPUT_NAMES)]

    @property
    def groups(self) -> np.ndarray:
        """Simulation id per row: rows of one simulation are correlated, split by group."""
        return self.meta["sim_id"]

    def subset(self, index: np.ndarray | Sequence[int]) -> Dataset:
        idx = np.asarray(index)
        return Dataset(self.X[idx], self.y[idx], {k: v[idx] for k, v in self.meta.items()})

    @staticmethod
    def concat(parts: Iterable[Dataset]) -> Dataset:
        ps = list(parts)
        if not ps:
            return Dataset(np.zeros((0, N_FEATURES)), np.zeros(0, dtype=object))
        return Dataset(
            np.vstack([p.X for p in ps]),
            np.concatenate([p.y for p in ps]),
            {k: np.concatenate([p.meta[k] for p in ps]) for k in META_COLUMNS},
        )

    def label_counts(self) -> dict[str, int]:
        return {lab: int(np.sum(self.y == lab)) for lab in LABELS}


def _fmt(name: str, v: float) -> str:
    if name in _INTEGRAL:
        return str(int(round(v)))
    s = FLOAT_FORMAT.format(v)
    return "0.000000" if s == "-0.000000" else s


def format_rows(ds: Dataset, *, header: bool = True) -> str:
    """The CSV text of ``ds`` (with the header line unless ``header=False``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(HEADER)
    for i in range(len(ds)):
        row = [_fmt(n, float(x)) for n, x in zip(FEATURE_NAMES, ds.X[i], strict=True)]
        row.append(str(ds.y[i]))
        for m in META_COLUMNS:
            if m in META_INT:
                row.append(str(int(ds.meta[m][i])))
            else:
                cell = str(ds.meta[m][i])
                if any(ch in cell for ch in ',"\r\n'):
                    raise ValueError(f"meta_{m} value {cell!r} must not contain commas, quotes or newlines")
                row.append(cell)
        w.writerow(row)
    return buf.getvalue()


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`framework.core.files.atomic_write`)."""
    atomic_write(path, text)


def write_dataset(ds: Dataset, path: str | Path) -> None:
    """Write ``ds`` as CSV to ``path``, atomically and byte-stably."""
    atomic_write_text(path, format_rows(ds))


def _col_offsets(line: str) -> list[int]:
    """1-based character column where each CSV cell of ``line`` starts (plain cells, no quotes)."""
    offsets = [1]
    for i, ch in enumerate(line):
        if ch == ",":
            offsets.append(i + 2)
    return offsets


#: The longest header line read before the file is known to be a dataset (the real one is ~1.3 kB).
MAX_HEADER_BYTES = 64 * 1024
_INT64 = (-(2**63), 2**63 - 1)


def _cell(text: str) -> str:
    """A data cell for an error message (short: a cell of a file with the dataset header)."""
    return repr(text if len(text) <= 32 else text[:32] + "...")


def read_dataset(path: str | Path) -> Dataset:
    """Read and validate a dataset CSV; the first bad cell raises :class:`DatasetError`.

    The message is ``FILE:LINE:COL: what is wrong (expected ...)`` where COL is the character
    column where the bad cell starts. Nothing of a file is echoed before its first line is the
    dataset header (the file may be anything: a path is a user's or a model file's), and only
    the first :data:`MAX_HEADER_BYTES` are read to decide that.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            first = fh.readline(MAX_HEADER_BYTES + 1)
            if len(first) > MAX_HEADER_BYTES or (first and not first.rstrip(b"\r\n").isascii()):
                raise DatasetError(f"{p}:1:1: not a dataset (the first line is not the dataset header)")
            text = (first + fh.read()).decode("utf-8")
    except FileNotFoundError:
        raise DatasetError(f"{p}: no such dataset file") from None
    except IsADirectoryError:
        raise DatasetError(f"{p}: is a directory, not a dataset file") from None
    except OSError as exc:
        raise DatasetError(f"{p}: cannot read dataset: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{p}: cannot read dataset: not UTF-8 text ({exc.reason})") from None
    lines = text.splitlines()
    if not lines:
        raise DatasetError(f"{p}:1:1: dataset file is empty (expected a header line)")
    header = lines[0].split(",")
    offsets = _col_offsets(lines[0])
    for j, name in enumerate(header):
        expected = HEADER[j] if j < len(HEADER) else None
        if name != expected:  # the file's content is not echoed: it may not be a dataset at all
            what = (
                f"column {j + 1} is one too many"
                if expected is None
                else f"column {j + 1} is not {expected!r}"
            )
            raise DatasetError(
                f"{p}:1:{offsets[j]}: {what} (the header must be the 51 features, "
                f"'label', then {', '.join('meta_' + m for m in META_COLUMNS)})"
            )
    if len(header) < len(HEADER):
        raise DatasetError(
            f"{p}:1:{len(lines[0]) + 1}: header has {len(header)} columns, expected "
            f"{len(HEADER)} (missing {HEADER[len(header)]!r})"
        )
    rows = lines[1:]
    n = len(rows)
    X = np.empty((n, N_FEATURES), dtype=np.float64)
    y = np.empty(n, dtype=object)
    meta = _empty_meta(n)
    lab_i = N_FEATURES
    for i, line in enumerate(rows):
        lineno = i + 2
        cells = line.split(",")
        offs = _col_offsets(line)
        if len(cells) != len(HEADER):
            raise DatasetError(f"{p}:{lineno}:1: row has {len(cells)} cells, expected {len(HEADER)}")
        for j in range(N_FEATURES):
            try:
                v = float(cells[j])
            except ValueError:
                v = float("nan")
            feat = FEATURES[j]
            if not np.isfinite(v) or v < feat.low - 1e-9 or v > feat.high + 1e-9:
                raise DatasetError(
                    f"{p}:{lineno}:{offs[j]}: {feat.name} = {_cell(cells[j])} (expected a "
                    f"number in [{feat.low:g}, {feat.high:g}])"
                )
            X[i, j] = v
        if cells[lab_i] not in LABELS:
            raise DatasetError(
                f"{p}:{lineno}:{offs[lab_i]}: label = {_cell(cells[lab_i])} (expected one of "
                f"{', '.join(LABELS)})"
            )
        y[i] = cells[lab_i]
        for k, m in enumerate(META_COLUMNS):
            j = lab_i + 1 + k
            if m in META_INT:
                try:
                    v_int = int(cells[j]) if len(cells[j]) <= 20 else None
                except ValueError:
                    v_int = None
                if v_int is None or not _INT64[0] <= v_int <= _INT64[1]:
                    raise DatasetError(
                        f"{p}:{lineno}:{offs[j]}: meta_{m} = {_cell(cells[j])} (expected a 64-bit integer)"
                    )
                meta[m][i] = v_int
            else:
                meta[m][i] = cells[j]
    if n == 0:
        raise DatasetError(f"{p}:2:1: dataset has a header but no rows")
    return Dataset(X, y, meta)


def dataset_from_rows(
    rows: Sequence[np.ndarray], labels: Sequence[str], meta: Mapping[str, Sequence[object]]
) -> Dataset:
    """Build a dataset from per-sample vectors, labels and metadata lists."""
    X = np.vstack(rows) if rows else np.zeros((0, N_FEATURES))
    return Dataset(X, np.asarray(labels, dtype=object), {k: np.asarray(v) for k, v in meta.items()})
