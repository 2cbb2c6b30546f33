"""The verdict criteria of the timing and adaptation claims, on hand-made summaries.

Each case builds the smallest summary a ``claims`` function reads, with figures chosen on both
sides of a criterion's threshold, so a criterion that drifts (or stops being two-sided) fails.
"""

from __future__ import annotations

from typing import Any

import pytest

from framework.experiments import adapt, timing
from framework.experiments.claims import FAILS, HOLDS, PARTLY


def _timing_summary(medians: dict[str, float], **overrides: dict[str, float]) -> dict[str, Any]:
    summary: dict[str, Any] = {}
    for m, med in medians.items():
        summary[m] = {
            "median": med,
            "mean": med,
            "p99": 2 * med,
            "std": 0.1 * med,
            "outlier_share": 0.02,
            "size_mb": 1.0,
        }
        summary[m].update(overrides.get(m, {}))
    return summary


def _verdict(claims: list[Any], claim_id: str) -> str:
    (c,) = [c for c in claims if c.id == claim_id]
    return str(c.verdict)


BASE = {"random": 0.1, "one_rule": 0.12, "dt": 0.5, "knn": 2.0, "lgbm": 1.0, "rf": 4.0, "adaboost": 100.0}


@pytest.mark.parametrize(
    ("rf_ms", "expected"),
    [(4.0, HOLDS), (3.0, HOLDS), (6.0, HOLDS), (19.0, PARTLY), (2.0, PARTLY), (1.2, FAILS), (0.5, FAILS)],
)
def test_rf_about_4x_slower_is_two_sided(rf_ms: float, expected: str) -> None:
    summary = _timing_summary({**BASE, "rf": rf_ms})
    assert _verdict(timing.claims(summary), "timing.rf_4x_slower") == expected


def test_rf_much_slower_says_so_in_the_reason() -> None:
    (c,) = [c for c in timing.claims(_timing_summary({**BASE, "rf": 19.0})) if c.id == "timing.rf_4x_slower"]
    assert "more than about 4x" in c.reason


@pytest.mark.parametrize(("order", "expected"), [("random", HOLDS), ("one_rule", PARTLY), ("dt", FAILS)])
def test_random_fastest(order: str, expected: str) -> None:
    medians = dict(BASE)
    if order == "one_rule":
        medians["one_rule"] = 0.05
    elif order == "dt":
        medians["one_rule"], medians["dt"] = 0.05, 0.01
    assert _verdict(timing.claims(_timing_summary(medians)), "timing.random_fastest") == expected


@pytest.mark.parametrize(("lgbm_ms", "expected"), [(0.9, HOLDS), (2.0, PARTLY), (10.0, FAILS)])
def test_lgbm_close_to_fastest_learned(lgbm_ms: float, expected: str) -> None:
    # the fastest learned model is DT at 0.5 ms; the baselines do not count
    medians = {**BASE, "lgbm": lgbm_ms, "rf": 4 * lgbm_ms}
    assert _verdict(timing.claims(_timing_summary(medians)), "timing.lgbm_close_to_fastest") == expected


@pytest.mark.parametrize(("rf_mb", "expected"), [(12.0, HOLDS), (5.0, PARTLY), (2.0, FAILS)])
def test_lgbm_file_10x_smaller(rf_mb: float, expected: str) -> None:
    summary = _timing_summary(BASE, rf={"size_mb": rf_mb})
    assert _verdict(timing.claims(summary), "timing.lgbm_10x_smaller") == expected


def _curve(
    first: float, last: float, low: float, plateau: int | None, last_per_rep: list[float]
) -> dict[str, Any]:
    return {
        "first": first,
        "last": last,
        "plateau": {"talks": plateau},
        "gain": {"estimate": last - first, "low": low, "high": last - first + 0.1},
        "last_per_rep": last_per_rep,
    }


@pytest.mark.parametrize(
    ("low", "plateau", "rf_last", "expected"),
    [
        (0.05, 12, 0.3, HOLDS),  # significant rise, plateau by 15 + 5, above no adaptation
        (0.05, 30, 0.3, PARTLY),  # plateau too late
        (0.05, 12, 0.05, PARTLY),  # ends below the non-adapting model
        (-0.01, 12, 0.3, FAILS),  # rise not significant
    ],
)
def test_rf_adaptation_criterion(low: float, plateau: int, rf_last: float, expected: str) -> None:
    curves = {
        "rf-retrain": _curve(0.0, rf_last, low, plateau, [rf_last] * 5),
        "rf-none": _curve(0.1, 0.1, -0.1, None, [0.1] * 5),
    }
    assert _verdict(adapt.claims(curves), "adapt.rf_improves") == expected


@pytest.mark.parametrize(
    ("ensemble_last", "expected"),
    [([0.0, 0.01, -0.01, 0.0, 0.0], HOLDS), ([0.3, -0.05, 0.2, 0.0, 0.3], PARTLY), ([0.5] * 5, FAILS)],
)
def test_ensemble_worse_than_base(ensemble_last: list[float], expected: str) -> None:
    base = [0.2, 0.22, 0.18, 0.2, 0.21]
    curves = {
        "lgbm-ensemble": _curve(0.0, sum(ensemble_last) / 5, 0.0, None, ensemble_last),
        "lgbm-none": _curve(0.2, sum(base) / 5, 0.0, None, base),
    }
    assert _verdict(adapt.claims(curves), "adapt.ensemble_worse") == expected


# --------------------------------------------------------------------------- horizon and cleaned models
def _row(objective: str, horizon: int, diff: float, low: float, at_opt: float = 1.0) -> dict[str, Any]:
    cmp = {"mean_diff": diff, "ci": {"low": low, "high": diff + (diff - low)}, "p": 0.01, "p_holm": 0.02}
    return {
        "objective": objective,
        "horizon": horizon,
        "reward_mean": 1.0 + diff,
        "at_optimum": at_opt,
        "moves_away": 0.0,
        "undo_pairs": 0.0,
        "vs_paper": cmp,
        "vs_h1": cmp,
    }


def _horizon_personas(shipped_low: float, look_low: float, look_at_opt: float = 1.0) -> dict[str, Any]:
    ref = {
        "objective": "labels",
        "horizon": 1,
        "reward_mean": 1.0,
        "at_optimum": 0.9,
        "moves_away": 0.0,
        "undo_pairs": 0.0,
    }

    def settings(low: float, at_opt: float) -> dict[str, Any]:
        return {
            "paper H=1": ref,
            "levels H=2": _row("levels", 2, low + 0.1, low, at_opt),
            "levels H=3": _row("levels", 3, low + 0.1, low, at_opt),
            "labels H=2": _row("labels", 2, -1.0, -2.0, 0.1),
        }  # the old objective is not judged

    return {
        "talkative": {"kind": "greedy-optimal", "settings": settings(shipped_low, 1.0)},
        "lively": {"kind": "look-ahead", "settings": settings(look_low, look_at_opt)},
    }


@pytest.mark.parametrize(
    ("shipped_low", "expected"), [(-0.01, HOLDS), (-0.049, HOLDS), (-0.1, PARTLY), (-0.3, FAILS)]
)
def test_horizon_non_inferiority_margin(shipped_low: float, expected: str) -> None:
    from framework.experiments import horizon

    claims = horizon.claims(_horizon_personas(shipped_low, 0.5), margin=0.05)
    assert _verdict(claims, "horizon.non_inferior") == expected


@pytest.mark.parametrize(
    ("look_low", "at_opt", "expected"), [(0.2, 1.0, HOLDS), (-0.05, 1.0, PARTLY), (-0.3, 0.5, FAILS)]
)
def test_horizon_superiority_says_why_it_fails(look_low: float, at_opt: float, expected: str) -> None:
    from framework.experiments import horizon

    (c,) = [c for c in horizon.claims(_horizon_personas(0.0, look_low, at_opt)) if c.id == "horizon.superior"]
    assert c.verdict == expected
    if expected != HOLDS:
        assert "lively levels H=2" in c.reason and "ends at the optimum" in c.reason


@pytest.mark.parametrize(
    ("lgbm_if", "p_holm", "expected"),
    [(0.05, 0.4, HOLDS), (-0.05, 0.4, PARTLY), (0.3, 0.001, PARTLY), (-0.3, 0.001, FAILS)],
)
def test_cleaned_models_not_significantly_better(lgbm_if: float, p_holm: float, expected: str) -> None:
    from framework.experiments import evaluate
    from framework.experiments.common import QUICK
    from framework.experiments.stats import KruskalResult

    def c(model: str, o: str, diff: float, p: float) -> dict[str, Any]:
        return {
            "model": model,
            "outliers": o,
            "diff": diff,
            "ci": {"low": diff - 0.1, "high": diff + 0.1},
            "p_holm": p,
        }

    cleaned: Any = {
        "lgbm-if": c("lgbm", "if", lgbm_if, p_holm),
        "lgbm-lof": c("lgbm", "lof", lgbm_if, 0.9),
        "rf-if": c("rf", "if", 0.0, 0.9),
    }
    summary = evaluate.EvaluateSummary(
        protocol=QUICK,
        rewards={},
        summary={},
        ranking=["x"],
        kruskal=KruskalResult(0.0, 1.0, 0, 0),
        pairs=[],
        labels={},
        actions={},
        cleaned=cleaned,
    )
    assert _verdict(evaluate.claims(summary), "evaluate.cleaned_not_significant") == expected


def test_horizon_talk_metrics_count_moves_away_and_undo_pairs() -> None:
    from types import SimpleNamespace

    from framework.experiments import horizon
    from framework.interaction.expressive_state import ExpressiveState

    opt = ExpressiveState(gesture_style="vivid")
    actions = ["gesture_vivid", "gesture_normal", "gesture_vivid", "nothing", "louder", "quieter"]
    samples, s = [], ExpressiveState()
    for a in actions:
        samples.append(SimpleNamespace(robot_before=s, action=a))
        s = s.apply(a)
    ended, away, undo = horizon._talk_metrics(samples, opt)  # noqa: SLF001
    # states: default, opt, default, opt, opt, opt+loud, opt
    assert ended and away == 2 and undo == 3
    assert horizon.persona_kind("talkative") == "greedy-optimal"
    assert {horizon.persona_kind(p) for p in ("lively", "steady", "contrast")} == {"look-ahead"}


def _look_ahead(objective_gain: float, horizon_gains: tuple[float, float]) -> dict[str, Any]:
    """A look-ahead persona: levels H=1 minus the paper's H=1 is ``objective_gain``; levels H=2 and
    H=3 minus levels H=1 are ``horizon_gains`` (their CI low 0.05 below the mean)."""

    def cmp(diff: float) -> dict[str, Any]:
        return {"mean_diff": diff, "ci": {"low": diff - 0.05, "high": diff + 0.05}, "p": 0.01, "p_holm": 0.02}

    settings: dict[str, Any] = {"levels H=1": {**_row("levels", 1, objective_gain, objective_gain - 0.05)}}
    del settings["levels H=1"]["vs_h1"]
    for h, gain in zip((2, 3), horizon_gains, strict=True):
        settings[f"levels H={h}"] = {
            **_row("levels", h, objective_gain + gain, objective_gain + gain - 0.05),
            "vs_h1": cmp(gain),
        }
    return {"kind": "look-ahead", "settings": settings}


@pytest.mark.parametrize(
    ("gains", "expected"),
    [
        ({"lively": (1.3, 1.3), "steady": (0.5, 0.4)}, HOLDS),
        # steady: the level objective gets the whole gain at H=1 already (as in the 300-person run)
        ({"lively": (1.3, 1.3), "steady": (0.0, 0.0)}, PARTLY),
        ({"lively": (1.3, 0.02), "steady": (0.0, 0.0)}, FAILS),
    ],
)
def test_horizon_gain_compares_with_the_same_objective_at_h1(
    gains: dict[str, tuple[float, float]], expected: str
) -> None:
    from framework.experiments import horizon
    from framework.experiments.common import QUICK

    summary: Any = {
        "talkative": _horizon_personas(0.0, 0.5)["talkative"],
        **{p: _look_ahead(7.8 if p == "steady" else 0.2, g) for p, g in gains.items()},
    }
    claims = {c.id: c for c in horizon.claims(summary)}
    # the superiority verdict is against the paper's H=1 and says so; it stays as it was
    assert claims["horizon.superior"].verdict == HOLDS
    assert "label objective, H=1" in claims["horizon.superior"].paper
    gain = claims["horizon.horizon_gain"]
    assert gain.verdict == expected
    assert "same objective at H=1" in gain.paper and "steady levels H=2 minus levels H=1" in gain.ours
    if expected == PARTLY:
        assert gain.reason.startswith("1 of 2 look-ahead personas gain nothing from the horizon: steady:")
        assert (
            "levels H=1 minus the paper's H=1 is already +7.800" in gain.reason
            and "lively" not in gain.reason
        )
    found = [f for f in horizon.findings(summary, QUICK) if "(look-ahead)" in f]
    assert [f.split(" ")[0] for f in found] == list(gains)
    assert ("the horizon adds nothing significant" in found[1]) == (expected != HOLDS)


def test_no_horizon_gain_claim_without_look_ahead_personas() -> None:
    from framework.experiments import horizon

    summary: Any = {"talkative": _horizon_personas(0.0, 0.5)["talkative"]}
    assert [c.id for c in horizon.claims(summary)] == ["horizon.non_inferior"]
