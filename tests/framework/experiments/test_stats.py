"""The statistics of the reproduction on known inputs (scipy, hand-computed values)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps
from sklearn.metrics import f1_score

from framework.experiments import stats


def test_holm_hand_computed() -> None:
    # sorted p: 0.01, 0.02, 0.03, 0.04 with m = 4 -> 0.04, 0.06, 0.06 (monotone), 0.06
    p = [0.03, 0.01, 0.04, 0.02]
    adj = stats.holm(p)
    np.testing.assert_allclose(adj, [0.06, 0.04, 0.06, 0.06])
    # capped at 1 and monotone
    np.testing.assert_allclose(stats.holm([0.5, 0.4, 0.9]), [1.0, 1.0, 1.0])
    assert stats.holm([]).size == 0


def test_holm_matches_reference_definition() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 0.2, size=15)
    m = p.size
    order = np.argsort(p)
    expected = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        expected[i] = running
    np.testing.assert_allclose(stats.holm(p), expected)


def test_kruskal_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    g = {"a": rng.normal(0, 1, 40), "b": rng.normal(0.5, 1, 35), "c": rng.normal(1, 2, 30)}
    res = stats.kruskal_wallis(g)
    ref = sps.kruskal(*g.values())
    assert res.statistic == pytest.approx(ref.statistic)
    assert res.pvalue == pytest.approx(ref.pvalue)
    assert res.df == 2 and res.n == 105
    # identical values everywhere: no evidence, no exception
    assert stats.kruskal_wallis({"a": [1.0, 1.0], "b": [1.0, 1.0]}).pvalue == 1.0


def test_cliffs_delta_hand_computed() -> None:
    # a=[1,2,3], b=[2,2]: pairs a>b: 3>2 twice = 2; a<b: 1<2 twice = 2; ties: 2=2 twice -> 0
    assert stats.cliffs_delta([1, 2, 3], [2, 2]) == 0.0
    # complete dominance
    assert stats.cliffs_delta([5, 6, 7], [1, 2]) == 1.0
    assert stats.cliffs_delta([1, 2], [5, 6, 7]) == -1.0
    # [1,4] vs [2,3]: 4>2, 4>3 -> 2 greater; 1<2, 1<3 -> 2 less -> 0; [3,4] vs [1,3.5]:
    # greater: 3>1, 4>1, 4>3.5 = 3; less: 3<3.5 = 1 -> (3-1)/4
    assert stats.cliffs_delta([3, 4], [1, 3.5]) == pytest.approx(0.5)
    assert stats.effect_magnitude(0.1) == "negligible"
    assert stats.effect_magnitude(-0.2) == "small"
    assert stats.effect_magnitude(0.4) == "medium"
    assert stats.effect_magnitude(0.9) == "large"


def test_pairwise_mannwhitney_against_scipy_and_holm() -> None:
    rng = np.random.default_rng(1)
    g = {"lgbm": rng.normal(3, 1, 50), "rf": rng.normal(2.8, 1, 50), "random": rng.normal(0, 1, 50)}
    res = stats.pairwise_mannwhitney(g)
    assert [(r.a, r.b) for r in res] == [("lgbm", "rf"), ("lgbm", "random"), ("rf", "random")]
    raw = [
        sps.mannwhitneyu(g[a], g[b], alternative="two-sided").pvalue
        for a, b in [("lgbm", "rf"), ("lgbm", "random"), ("rf", "random")]
    ]
    np.testing.assert_allclose([r.pvalue for r in res], raw)
    np.testing.assert_allclose([r.p_holm for r in res], stats.holm(raw))
    for r in res:
        # rank-biserial of U equals Cliff's delta
        assert r.rank_biserial == pytest.approx(r.cliffs_delta)
    lr, sign = stats.find_pair(res, "random", "lgbm")
    assert sign == -1 and lr.significant and lr.cliffs_delta > 0.474
    assert not stats.find_pair(res, "lgbm", "rf")[0].significant


def test_bootstrap_mean_ci_covers_and_is_seeded() -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(10.0, 2.0, 400)
    ci = stats.bootstrap_mean_ci(x, seed=7)
    assert ci.low < x.mean() < ci.high
    # width close to the normal-theory interval 2 * 1.96 * s / sqrt(n)
    expected = 2 * 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert (ci.high - ci.low) == pytest.approx(expected, rel=0.15)
    assert ci == stats.bootstrap_mean_ci(x, seed=7)
    assert ci != stats.bootstrap_mean_ci(x, seed=8)


def test_bootstrap_diff_ci_detects_shift() -> None:
    rng = np.random.default_rng(2)
    a, b = rng.normal(1.0, 1, 300), rng.normal(0.0, 1, 300)
    d = stats.bootstrap_diff_ci(a, b, seed=0)
    assert d.excludes_zero and d.low > 0
    same = stats.bootstrap_diff_ci(a, a + rng.normal(0, 0.01, 300), seed=0)
    assert same.contains(0.0)


def test_group_bootstrap_is_wider_for_correlated_groups() -> None:
    rng = np.random.default_rng(4)
    # 30 groups of 12 nearly identical values: the effective sample size is 30, not 360
    centres = rng.normal(0, 1, 30)
    values = np.repeat(centres, 12) + rng.normal(0, 0.01, 360)
    groups = np.repeat(np.arange(30), 12)

    def mean(idx: np.ndarray) -> float:
        return float(values[idx].mean())

    plain = stats.bootstrap_statistic_ci(mean, values.size, seed=1, n_boot=500)
    grouped = stats.bootstrap_statistic_ci(mean, values.size, groups=groups, seed=1, n_boot=500)
    assert (grouped.high - grouped.low) > 2.5 * (plain.high - plain.low)


def test_macro_f1_matches_sklearn() -> None:
    rng = np.random.default_rng(9)
    y = rng.integers(0, 3, 500)
    p = np.where(rng.random(500) < 0.6, y, rng.integers(0, 3, 500))
    assert stats.macro_f1(y, p, 3) == pytest.approx(f1_score(y, p, average="macro"))
    # a class never predicted nor present counts 0 like sklearn with explicit labels
    y2, p2 = np.array([0, 1, 0, 1]), np.array([0, 1, 1, 1])
    ref = f1_score(y2, p2, average="macro", labels=[0, 1, 2], zero_division=0)
    assert stats.macro_f1(y2, p2, 3) == pytest.approx(ref)


def test_plateau_on_known_curves() -> None:
    # rises linearly from 0.5 to 1.0 over 15 talks, then flat at 1.0 for 35 talks
    curve = np.concatenate([np.linspace(0.5, 1.0, 15), np.full(35, 1.0)])
    p = stats.plateau(curve, tolerance=0.05, smoothing=1)
    # band: 1.0 - 0.05 * 1.0 = 0.95; linspace step 0.5/14: first value >= 0.95 is index 13 -> talk 14
    assert p.final == pytest.approx(1.0) and p.threshold == pytest.approx(0.95)
    assert p.talks == 14
    # smoothing delays the plateau a little, never advances it
    smoothed = stats.plateau(curve, smoothing=3).talks
    assert smoothed is not None and smoothed >= 14
    # a flat curve has nothing to learn
    assert stats.plateau(np.full(20, 0.7)).talks == 1
    # a curve that falls at the very end never stays within the band: not reached
    dropping = np.concatenate([np.full(45, 1.0), np.full(5, 0.0)])
    assert stats.plateau(dropping, final_window=10, smoothing=1).talks is None
    # a dip in the middle moves the plateau after the dip (must *stay* within the band)
    dip = np.full(30, 1.0)
    dip[20] = 0.0
    assert stats.plateau(dip, smoothing=1).talks == 22
    with pytest.raises(ValueError):
        stats.plateau([])


def test_knee_of_a_broken_stick_curve() -> None:
    # rises linearly from 0.5 to 1.0 until talk 15, then flat: the knee is talk 15 exactly
    t = np.arange(1, 51)
    curve = 0.5 + 0.5 * (np.minimum(t, 15) - 1) / 14
    k = stats.knee(curve)
    assert k.talks == 15 and k.level == pytest.approx(1.0) and k.slope == pytest.approx(0.5 / 14)
    assert (k.low, k.high, k.n_boot) == (None, None, 0)  # one curve: no CI
    # 30 noisy repetitions around it: the knee stays near 15 and the CI covers it
    rng = np.random.default_rng(3)
    reps = curve + rng.normal(0.0, 0.15, size=(30, t.size))
    k = stats.knee(reps, seed=1)
    assert k.talks is not None and abs(k.talks - 15) <= 2
    assert k.low is not None and k.high is not None and k.low <= 15 <= k.high
    assert k.n_boot == 1000
    assert stats.knee(reps, seed=1) == k  # seeded
    # the band rule on the same noisy mean: noise wider than its band pushes it far later
    band = stats.plateau(reps.mean(axis=0)).talks
    assert band is None or band >= k.talks


def test_knee_edge_cases() -> None:
    assert stats.knee(np.full(20, 0.7)).talks == 1  # flat: nothing to learn
    assert stats.knee(np.linspace(1.0, 0.0, 20)).talks == 1  # falling: nothing learned
    assert stats.knee(np.linspace(0.0, 1.0, 20)).talks is None  # still rising at the end
    assert stats.knee([0.3]).talks == 1
    with pytest.raises(ValueError):
        stats.knee([])


def test_describe_box_statistics() -> None:
    x = np.array([1, 2, 3, 4, 100.0])
    s = stats.describe(x)
    assert s["median"] == 3 and s["q1"] == 2 and s["q3"] == 4 and s["iqr"] == 2
    assert s["outlier_share"] == pytest.approx(0.2)  # 100 > 4 + 1.5 * 2
    assert s["n"] == 5 and s["maximum"] == 100
