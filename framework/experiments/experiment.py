"""What every experiment is: compute, summarise, render, with typed data between the steps.

An experiment of the report (:data:`EXPERIMENTS`) is an :class:`Experiment` in the module of
its name (``framework.experiments.<name>.EXPERIMENT``), in three steps:

* :meth:`Experiment.compute` ``(protocol, runner) -> Raw`` runs the simulations and trainings
  through the :class:`~framework.experiments.runner.Runner` (every finished unit is cached in
  ``DIR/cache``, so an interrupted run resumes) and returns the raw per-unit results, a
  :class:`RawResults` dataclass;
* :meth:`Experiment.summarise` ``(raw) -> Summary`` turns them into the section's summary
  (descriptive statistics, confidence intervals, tests, findings): pure, no files, no plots;
  :meth:`Experiment.claims` ``(summary)`` gives the verdicts on the paper's claims from it;
* :meth:`Experiment.render` ``(summary, out_dir) -> paths`` writes the section: CSV, figures
  (PNG) and ``section.json`` with the Markdown tables, from which ``report.md`` is assembled.

The suite saves the raw results of every section it computes as ``DIR/<name>/raw.json``
(:func:`save_raw`), so that a section can be summarised and rendered again from them alone,
without computing anything (:func:`load_raw`), and gives the same bytes.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar, cast

from framework.core.errors import ConfigError
from framework.experiments.common import Protocol
from framework.experiments.output import SECTION_FILE
from framework.experiments.runner import Runner, to_json, write_json_atomic

if TYPE_CHECKING:
    from framework.experiments.claims import Claim

#: The file of a section's raw results, in ``DIR/<name>/``.
RAW_FILE = "raw.json"
#: Version of the layout of ``raw.json`` (a file of another version is recomputed, not misread).
RAW_FORMAT = 1


@dataclass(frozen=True)
class Entry:
    """One experiment of the report: its name (= module and folder) and its report heading."""

    name: str
    heading: str


#: The report's experiments, in report order.
EXPERIMENTS: tuple[Entry, ...] = (
    Entry("compare", "Model comparison (Tables 2-5)"),
    Entry("evaluate", "Evaluation with MPC (Fig. 5)"),
    Entry("timing", "Decision time (Fig. 6)"),
    Entry("adapt", "Adaptation (Fig. 7)"),
    Entry("horizon", "Prediction horizon (beyond the paper)"),
    Entry("rl", "Reinforcement learning vs. MPC (beyond the paper)"),
)
NAMES: tuple[str, ...] = tuple(e.name for e in EXPERIMENTS)


@dataclass(frozen=True)
class RawResults:
    """What :meth:`Experiment.compute` returns: the protocol, and in subclasses the per-unit
    results as JSON-able fields (numbers, strings, lists, dicts: typed with ``TypedDict``)."""

    protocol: Protocol

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["protocol"] = self.protocol.to_dict()
        return d

    @classmethod
    def from_dict(cls: type[RawT], d: Mapping[str, Any]) -> RawT:
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in d]
        if missing:
            raise KeyError(", ".join(missing))
        values = {n: d[n] for n in names}
        values["protocol"] = Protocol.from_dict(d["protocol"])
        return cls(**values)

    def saved(self: RawT) -> RawT:
        """These results as :func:`load_raw` reads them back (the JSON round trip), so that a
        section rendered now and one re-rendered from ``raw.json`` later are the same bytes."""
        return type(self).from_dict(to_json(self.to_dict()))


@dataclass(frozen=True)
class SectionSummary:
    """What :meth:`Experiment.summarise` returns: the protocol, and in subclasses the section's
    statistics (and the data its CSV files and figures show)."""

    protocol: Protocol


RawT = TypeVar("RawT", bound=RawResults)
SummaryT = TypeVar("SummaryT", bound=SectionSummary)


class Experiment(ABC, Generic[RawT, SummaryT]):
    """One section of the report: see the module documentation for the three steps."""

    #: the experiment's name: its module, its folder ``DIR/<name>``, its cache part
    name: ClassVar[str]
    #: the section's title (``section.json``)
    title: ClassVar[str]
    #: the class of :meth:`compute`'s results (what :func:`load_raw` builds)
    raw_type: ClassVar[type[RawResults]]

    @abstractmethod
    def compute(self, protocol: Protocol, runner: Runner) -> RawT:
        """Run (or reuse from the cache) every unit of work; the raw per-unit results."""

    @abstractmethod
    def summarise(self, raw: RawT) -> SummaryT:
        """The section's statistics from the raw results alone (pure: no files, no plots)."""

    def claims(self, summary: SummaryT) -> list[Claim]:
        """The verdicts on the paper's claims (none for a study beyond the paper)."""
        return []

    @abstractmethod
    def render(self, summary: SummaryT, out_dir: Path) -> list[Path]:
        """Write the section into ``out_dir`` (``DIR/<name>``); the files written."""

    def write_section(self, summary: SummaryT, out_dir: Path, fields: dict[str, Any]) -> Path:
        """``out_dir/section.json``: the section's ``fields`` (protocol text, tables, figures, CSV
        links, statistics) with its name, title, verdicts and protocol."""
        path = out_dir / SECTION_FILE
        write_json_atomic(
            path,
            {
                "name": self.name,
                "title": self.title,
                **fields,
                "claims": [c.to_dict() for c in self.claims(summary)],
                "protocol_params": summary.protocol.to_dict(),
            },
        )
        return path


def get(name: str) -> Experiment[Any, Any]:
    """The experiment called ``name`` (its module is imported now)."""
    if name not in NAMES:
        raise ConfigError(f"unknown experiment {name!r} (known: {', '.join(NAMES)})")
    module = importlib.import_module(f"framework.experiments.{name}")
    exp: Experiment[Any, Any] = module.EXPERIMENT
    return exp


def raw_path(out: Path, name: str) -> Path:
    return Path(out) / name / RAW_FILE


def save_raw(out: Path, name: str, raw: RawT) -> RawT:
    """Write ``raw`` to ``DIR/<name>/raw.json``; returns it as read back (:meth:`RawResults.saved`)."""
    # in the order of the results (rows, settings, variants): the summary and the files keep it
    write_json_atomic(
        raw_path(out, name), {"experiment": name, "format": RAW_FORMAT, "raw": raw.to_dict()}, sort_keys=False
    )
    return raw.saved()


def load_raw(out: Path, exp: Experiment[RawT, Any]) -> RawT:
    """The raw results saved by :func:`save_raw` for ``exp`` in ``DIR``."""
    path = raw_path(out, exp.name)
    if not path.exists():
        raise ConfigError(f"{path}: no saved raw results of {exp.name}; compute the section first")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ConfigError(f"{path}: unreadable raw results ({e}); compute the section again") from None
    if not isinstance(doc, dict) or doc.get("experiment") != exp.name or doc.get("format") != RAW_FORMAT:
        raise ConfigError(
            f"{path}: not raw results of {exp.name} in format {RAW_FORMAT}; compute the section again"
        )
    try:
        return cast(RawT, exp.raw_type.from_dict(doc["raw"]))
    except (KeyError, TypeError, ValueError, ConfigError) as e:
        raise ConfigError(f"{path}: incomplete raw results ({e}); compute the section again") from None
