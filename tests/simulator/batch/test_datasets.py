"""Dataset generation: label distribution, determinism, resume, file format, CLI."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from framework.cli.main import main
from framework.core.errors import ConfigError, DatasetError
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.features import FEATURE_NAMES, LABELS
from framework.learning.dataset import HEADER, Dataset, read_dataset, write_dataset
from simulator.batch.datasets import CHUNK_SIMS, generate_dataset, parts_dir, replay_simulation

_STATS: dict[str, Any] = {}


@pytest.fixture(scope="session")
def base_dataset() -> Dataset:
    """The paper-sized base dataset: 3000 simulations x 12 rounds, generated once on both cores."""
    return generate_dataset(3000, persona="talkative", seed=0, workers=2, stats=_STATS)


def test_no_memory_growth_over_36000_samples(base_dataset: Dataset) -> None:
    """Each worker's resident memory stays flat over its ~18,000 samples (one durable_rules
    session per sample, freed after it; a leaked session costs ~1 MB)."""
    rss = _STATS["worker_rss_kb"]
    assert len(rss) == 2 and sum(len(v) for v in rss.values()) == 3000 // CHUNK_SIMS
    for pid, series in rss.items():
        assert len(series) >= 20, (pid, series)
        settled = series[2:]  # the first chunks load modules and compile the rules
        growth = max(settled) - settled[0]
        assert growth < 8_000, f"worker {pid} grew by {growth} kB over {len(series)} chunks: {series}"


def test_base_dataset_labels_are_not_degenerate(base_dataset: Dataset) -> None:
    ds = base_dataset
    assert len(ds) == 36_000
    counts = ds.label_counts()
    for label in LABELS:
        assert counts[label] / len(ds) >= 0.10, counts
    action = ds.X[:, FEATURE_NAMES.index("action")].astype(int)
    for i, name in enumerate(ADAPTIVE_ACTIONS):
        seen = set(ds.y[action == i])
        assert seen == set(LABELS), (name, seen)
    # every gaze strategy is drawn, one per simulation
    strat = ds.X[:, [FEATURE_NAMES.index(f"robot_gaze_strategy_{s}") for s in ("human", "stare", "random")]]
    assert (strat.sum(axis=1) == 1).all() and (strat.sum(axis=0) > 9000).all()
    assert sorted(set(ds.meta["round"])) == list(range(1, 13))
    assert len(set(ds.groups)) == 3000


def test_labels_depend_on_state_and_action(base_dataset: Dataset) -> None:
    """Good and bad labels agree with the reward of Eq. 1 and with the persona's preferences."""
    ds = base_dataset
    action = ds.X[:, FEATURE_NAMES.index("action")].astype(int)
    vivid = ds.y[action == ADAPTIVE_ACTIONS.index("gesture_vivid")]
    calm = ds.y[action == ADAPTIVE_ACTIONS.index("gesture_calm")]
    assert np.mean(vivid == "good") > 0.5 > np.mean(calm == "good")
    from framework.interaction.reward import PAPER_REWARD

    n = len(FEATURE_NAMES)
    before = ds.X[:, 5:18]
    after = ds.X[:, n - 13 :]
    r = PAPER_REWARD.from_vectors(before, after)
    assert r[ds.y == "good"].mean() > 0.5 > -0.5 > r[ds.y == "bad"].mean()


def test_same_seed_same_bytes_whatever_the_workers(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    generate_dataset(2 * CHUNK_SIMS + 3, seed=7, workers=1, out=a)
    generate_dataset(2 * CHUNK_SIMS + 3, seed=7, workers=2, out=b)
    assert a.read_bytes() == b.read_bytes()
    generate_dataset(2 * CHUNK_SIMS + 3, seed=8, workers=2, out=c)
    assert a.read_bytes() != c.read_bytes()
    ds = read_dataset(a)
    assert len(ds) == 12 * (2 * CHUNK_SIMS + 3) and set(ds.meta["seed"]) == {7}
    assert not parts_dir(a).exists()


def test_resume_after_interruption(tmp_path: Path) -> None:
    full, part = tmp_path / "full.csv", tmp_path / "part.csv"
    n = 3 * CHUNK_SIMS
    generate_dataset(n, seed=3, workers=1, out=full)
    # the first run "dies" after one chunk: no output file, one chunk kept
    generate_dataset(n, seed=3, workers=1, out=part, max_chunks=1)
    assert not part.exists()
    assert len(list(parts_dir(part).glob("chunk_*.csv"))) == 1
    # a re-run with other arguments refuses to mix runs
    with pytest.raises(ConfigError, match="unfinished run with other arguments"):
        generate_dataset(n, seed=4, workers=1, out=part)
    ds = generate_dataset(n, seed=3, workers=2, out=part)
    assert part.read_bytes() == full.read_bytes()
    assert len(ds) == 12 * n and not parts_dir(part).exists()
    # the returned dataset is exactly what the file holds
    back = read_dataset(part)
    assert np.array_equal(back.X, ds.X) and list(back.y) == list(ds.y)


def test_individual_and_other_personas(tmp_path: Path) -> None:
    ds = generate_dataset(20, persona="reserved", seed=1, workers=1, individual=4)
    assert set(ds.meta["persona"]) == {"reserved"} and set(ds.meta["individual"]) == {"4"}
    assert len(set(ds.y)) == 3


def test_replay_reproduces_a_simulation() -> None:
    ds = generate_dataset(3, seed=11, workers=1)
    tr = replay_simulation(2, seed=11)
    rows = ds.X[ds.meta["sim_id"] == 2]
    assert np.allclose(np.vstack([s.features for s in tr.samples]), rows, atol=1e-6)
    assert [s.label for s in tr.samples] == list(ds.y[ds.meta["sim_id"] == 2])


def test_dataset_file_round_trip_and_errors(tmp_path: Path) -> None:
    ds = generate_dataset(2, seed=0, workers=1)
    p = tmp_path / "d.csv"
    write_dataset(ds, p)
    text = p.read_text()
    assert text.splitlines()[0].split(",") == list(HEADER)
    lines = text.splitlines()
    bad = tmp_path / "bad.csv"
    cells = lines[3].split(",")
    cells[FEATURE_NAMES.index("emotion_happy")] = "lots"
    bad.write_text("\n".join(lines[:3] + [",".join(cells)] + lines[4:]) + "\n")
    col = len(",".join(cells[: FEATURE_NAMES.index("emotion_happy")])) + 2
    with pytest.raises(DatasetError, match=rf"bad.csv:4:{col}: emotion_happy = 'lots' \(expected a number"):
        read_dataset(bad)
    cells = lines[2].split(",")
    cells[len(FEATURE_NAMES)] = "great"
    bad.write_text("\n".join(lines[:2] + [",".join(cells)] + lines[3:]) + "\n")
    with pytest.raises(
        DatasetError, match=r"bad.csv:3:\d+: label = 'great' \(expected one of bad, neutral, good"
    ):
        read_dataset(bad)
    bad.write_text(lines[0].replace("emotion_happy", "emotion_joy") + "\n")
    with pytest.raises(DatasetError, match=r"bad.csv:1:\d+: column 9 is not 'emotion_happy'"):
        read_dataset(bad)
    bad.write_text("\n".join([lines[0], lines[1] + ",1"]) + "\n")
    with pytest.raises(DatasetError, match=r"bad.csv:2:1: row has 58 cells, expected 57"):
        read_dataset(bad)


def test_cli_generate_rules_explain(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "g.csv"
    assert (
        main(
            [
                "generate",
                "--sims",
                "4",
                "--persona",
                "talkative",
                "--out",
                str(out),
                "--seed",
                "2",
                "--workers",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "wrote 48 samples" in capsys.readouterr().err
    assert main(["rules", "talkative", "--plain"]) == 0
    listing = capsys.readouterr().out
    assert "mixed_emotion" in listing and listing.count("\n") >= 70
    assert main(["explain", "--persona", "talkative", "--seed", "2", "--sim", "1", "--round", "3"]) == 0
    text = capsys.readouterr().out
    assert "rules fired" in text and "label:" in text and "decided by rule" in text
    assert main(["explain", "--sample-row", f"{out}:5"]) == 0
    assert "label:" in capsys.readouterr().out
    assert main(["generate", "--sims", "2", "--persona", "nobody", "--out", str(out)]) == 2
    assert "unknown persona" in capsys.readouterr().err
    assert main(["explain", "--sample-row", f"{out}:999"]) == 2
    assert main(["generate", "--sims", "2", "--out", str(out), "--policy", "nosuch"]) == 2
    assert "nosuch" in capsys.readouterr().err


def test_cli_generate_with_a_decision_module_policy(tmp_path: Path) -> None:
    out = tmp_path / "fixed.csv"
    assert (
        main(
            [
                "generate",
                "--sims",
                "2",
                "--out",
                str(out),
                "--workers",
                "1",
                "--no-progress",
                "--policy",
                "fixed",
                "--policy-option",
                'actions=["louder"]',
            ]
        )
        == 0
    )
    ds = read_dataset(out)
    assert set(ds.X[:, FEATURE_NAMES.index("action")]) == {float(ADAPTIVE_ACTIONS.index("louder"))}


def test_no_stray_files(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    generate_dataset(1, out=out, workers=1)
    assert sorted(os.listdir(tmp_path)) == ["x.csv"]


def test_two_runs_never_write_one_output(tmp_path: Path) -> None:
    from simulator.batch.datasets import _lock_output

    out = tmp_path / "locked.csv"
    with _lock_output(out), pytest.raises(ConfigError, match="another 'hri generate' is writing"):
        generate_dataset(1, out=out, workers=1)  # as if another one were running
    generate_dataset(1, out=out, workers=1)
    assert out.exists()
