"""Decision-time and retraining benchmark of the MPC over every user model (the paper's Fig. 6).

Full run: the base dataset and LightGBM model from the default cache
(:func:`framework.app.bootstrap.ensure_default_model`, 3000 simulated talks), every other model
trained with the paper's hyper-parameters on the same 75% split; 3,600 decision states (the
held-out rows' "before" parts, 300 talks x 12 rounds). The models take turns in blocks of 50
decisions (side by side, so machine noise hits all models alike); AdaBoost and KNN (30-110 ms
per decision) decide on every 12th state only, to keep the run within minutes.

Figures: ``decision_ms_median_<model>`` / ``decision_ms_p99_<model>`` (H=1, one batched call);
LightGBM twice, side by side: ``..._lgbm_booster`` (LightGBM's own predict) and
``..._lgbm_compiled`` (the same trees compiled with lleaves,
:mod:`framework.learning.user_models.compiled`; ``lgbm_compile_s`` its compile time, measured now or
recorded in the cache entry, ``lgbm_compile_from_cache``); ``decision_ms_median`` /
``decision_ms_p99`` / ``decision_ms_median_lgbm`` are the path ``hri run`` uses by default
(compiled when lleaves is available, ``lgbm_default_compiled``); ``decision_speedup_lgbm_vs_rf``;
``decision_speedup_batched_vs_per_action`` (the issue's figure: the default batched decision
vs the paper's loop of one prediction per action, made as the paper's Python framework makes
it, through LightGBM's scikit-learn ``LGBMClassifier.predict_proba``, trained with the same
parameters, every 4th state; ``decision_ms_median_per_action_sklearn``; the same figure is also
reported as ``decision_speedup_batched_vs_sklearn_per_action``);
``decision_ms_median_per_action_same_predictor[_booster|_compiled]`` and
``decision_speedup_batched_vs_per_action_same_predictor[_booster|_compiled]`` (one call for 14
candidates vs one call per action through the *same* predictor: what batching alone buys once
per-call overhead is small; with the compiled trees about 3-4x, with the booster about 1.2x);
``decision_ms_median_h3`` (the label objective's beam search, default path;
``..._h3_booster`` on every 3rd state); ``decision_ms_median_h2_levels`` /
``decision_ms_median_h3_levels`` / ``..._p99_...`` (the multi-step ``levels`` objective:
dynamic programming over the 324 robot states, plus the one batched classifier call the
transcript shows, compiled LightGBM when available; target H=3 at most 10 ms median) and
``decision_ms_median_h3_levels_booster``; ``dp_ms_median_h3`` (the dynamic programme alone)
and ``h3_levels_dp_equals_exhaustive`` (share of states where it chose what enumerating all
2,744 sequences chooses);
``decision_ms_h3_exhaustive`` (full enumeration of 2,744 sequences, a few states);
``h3_beam_agreement`` (share of states where the beam chose the exhaustive search's first
action); ``retrain_s_lgbm`` / ``retrain_s_rf`` (600 new + 2,000 bootstrapped rows, as between
talks).

``--quick``: 60 simulated talks, 360 decisions, 50-100 estimators, labelled by ``quick = 1``;
its figures are not comparable with the targets.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from framework.decision.module import decide_now
from framework.decision.mpc import MPCDecision, context_from_state, plan, plan_levels, plan_levels_exhaustive
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.features import N_STATE, candidate_matrix
from framework.learning.adaptation import AdaptationConfig, Adapter
from framework.learning.dataset import Dataset, read_dataset
from framework.learning.training import split_dataset, train_model
from framework.learning.transition_model import LevelModel, TransitionModel, robot_space
from framework.learning.user_models import UserModel, load_model
from framework.learning.user_models.compiled import CompiledLightGBM

MODELS = ("random", "one_rule", "dt", "knn", "lgbm", "rf", "adaboost")
QUICK_PARAMS: dict[str, dict[str, Any]] = {
    "rf": {"n_estimators": 50},
    "adaboost": {"n_estimators": 100},
    "lgbm": {"n_estimators": 100},
}
#: Models take turns in blocks of this many decisions: side by side in one run (machine noise
#: hits all alike), but each model runs warm, as on a robot that runs one model. (Alternating
#: every single decision made LightGBM 30-40% slower: RF, AdaBoost and KNN evict its trees
#: from the CPU caches.)
BLOCK = 50
#: AdaBoost and KNN decide on every 12th state (300 of 3,600), the others on all of them.
SLOW_EVERY = 12
TARGETS = {
    "decision_ms_median": (1.0, "max"),
    "decision_speedup_lgbm_vs_rf": (4.0, "min"),
    "decision_speedup_batched_vs_per_action": (5.0, "min"),
    "decision_ms_median_h3": (20.0, "max"),
    "decision_ms_median_h3_levels": (10.0, "max"),
    "retrain_s_lgbm": (3.0, "max"),
    "decision_speedup_batched_vs_sklearn_per_action": (5.0, "min"),
}


def _data(quick: bool) -> tuple[Dataset, UserModel | None]:
    if quick:
        from simulator.batch.datasets import generate_dataset

        return generate_dataset(60, seed=0, workers=1), None
    from framework.app.bootstrap import default_dataset_path, ensure_default_model

    path = ensure_default_model()
    return read_dataset(default_dataset_path()), load_model(path).model


def _per_action(model: Any, state: np.ndarray) -> str:
    """The paper's loop: one prediction per candidate action."""
    best, best_v = "", -np.inf
    for i, a in enumerate(ADAPTIVE_ACTIONS):
        row = np.append(state, float(i)).reshape(1, -1)
        p = model.predict_proba(row)[0]
        v = p[2] - p[0]
        if v > best_v:
            best, best_v = a, v
    return best


def _sklearn_lgbm(train_ds: Dataset, quick: bool) -> Any:
    """LightGBM through its scikit-learn API with the paper's parameters (what a per-action
    loop in scikit-learn style calls)."""
    import lightgbm

    clf = lightgbm.LGBMClassifier(
        n_estimators=100 if quick else 500,
        learning_rate=0.4,
        num_leaves=80,
        subsample=1.0,
        n_jobs=1,
        random_state=0,
        deterministic=True,
        force_col_wise=True,
        verbose=-1,
    )
    return clf.fit(train_ds.model_inputs(), train_ds.y)


def _per_action_sklearn(clf: Any, state: np.ndarray) -> str:
    best, best_v = "", -np.inf
    for i, a in enumerate(ADAPTIVE_ACTIONS):
        p = clf.predict_proba(np.append(state, float(i)).reshape(1, -1))[0]
        v = p[list(clf.classes_).index("good")] - p[list(clf.classes_).index("bad")]
        if v > best_v:
            best, best_v = a, v
    return best


def _ms(ts: list[float]) -> tuple[float, float]:
    a = np.asarray(ts) * 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def run(quick: bool = False) -> dict[str, float]:
    ds, cached = _data(quick)
    train, test = split_dataset(ds, seed=0)
    train_ds = ds.subset(train)
    n_dec = 360 if quick else 3600
    states = ds.X[test, :N_STATE]
    states = states[np.linspace(0, len(states) - 1, n_dec).astype(int)]
    contexts = [context_from_state(s) for s in states]
    models: dict[str, UserModel] = {}
    train_s: dict[str, float] = {}
    for name in MODELS:
        if name == "lgbm" and cached is not None:
            models[name] = cached
            continue
        t0 = time.perf_counter()
        params = dict(QUICK_PARAMS.get(name, {}) if quick else {})
        if name == "rf" and not quick:
            params["n_jobs"] = 2  # training only; prediction of small batches uses one job
        models[name] = train_model(train_ds, name, params, seed=0, test_size=None, transition=False).model
        train_s[name] = time.perf_counter() - t0
    t0 = time.perf_counter()
    compiled = CompiledLightGBM.for_model(models["lgbm"])  # from the cache if compiled before
    compile_s = time.perf_counter() - t0
    if compiled is not None and compiled.from_cache and compiled.cache_path is not None:
        import json

        meta = json.loads(compiled.cache_path.with_suffix(".json").read_text(encoding="utf-8"))
        compile_s = float(meta["compile_s"])
    modules = {name: MPCDecision(model=m, compiled="never") for name, m in models.items()}
    modules["lgbm_booster"] = modules.pop("lgbm")
    if compiled is not None:
        modules["lgbm_compiled"] = MPCDecision(model=models["lgbm"], compiled="always")
    for mod in modules.values():
        mod.prepare()
    default = "lgbm_compiled" if compiled is not None else "lgbm_booster"
    predictors: dict[str, Any] = {"lgbm_booster": models["lgbm"]}
    if compiled is not None:
        predictors["lgbm_compiled"] = compiled
    times: dict[str, list[float]] = {name: [] for name in modules}
    per_action: dict[str, list[float]] = {name: [] for name in predictors}
    sk_clf = _sklearn_lgbm(train_ds, quick)
    per_action_sk: list[float] = []
    perf = time.perf_counter
    slow = {"adaboost", "knn"}  # 30-110 ms per decision: every SLOW_EVERY-th state only
    for start in range(0, len(contexts), BLOCK):  # side by side, block by block
        block = list(enumerate(contexts))[start : start + BLOCK]
        for name, mod in modules.items():
            for k, ctx in block:
                if name in slow and k % SLOW_EVERY:
                    continue
                t0 = perf()
                decide_now(mod, ctx)
                times[name].append(perf() - t0)
        for name, predictor in predictors.items():
            for _, ctx in block:
                t0 = perf()
                _per_action(predictor, ctx.state)
                per_action[name].append(perf() - t0)
        for k, ctx in block:
            if k % 4 == 0:
                t0 = perf()
                _per_action_sklearn(sk_clf, ctx.state)
                per_action_sk.append(perf() - t0)
    out: dict[str, float] = {"quick": 1.0 if quick else 0.0, "decisions": float(n_dec)}
    for name, ts in times.items():
        med, p99 = _ms(ts)
        out[f"decision_ms_median_{name}"] = med
        out[f"decision_ms_p99_{name}"] = p99
    out["lgbm_default_compiled"] = float(compiled is not None)
    out["lgbm_compile_s"] = compile_s if compiled is not None else float("nan")
    out["lgbm_compile_from_cache"] = float(compiled is not None and compiled.from_cache)
    out["decision_ms_median_lgbm"] = out["decision_ms_median"] = out[f"decision_ms_median_{default}"]
    out["decision_ms_p99_lgbm"] = out["decision_ms_p99"] = out[f"decision_ms_p99_{default}"]
    out["decision_speedup_lgbm_vs_rf"] = out["decision_ms_median_rf"] / out["decision_ms_median_lgbm"]
    for name, ts in per_action.items():
        suffix = "_same_predictor" + name.removeprefix("lgbm")
        out[f"decision_ms_median_per_action{suffix}"] = _ms(ts)[0]
        out[f"decision_speedup_batched_vs_per_action{suffix}"] = (
            out[f"decision_ms_median_per_action{suffix}"] / out[f"decision_ms_median_{name}"]
        )
    default_suffix = "_same_predictor" + default.removeprefix("lgbm")
    out["decision_ms_median_per_action_same_predictor"] = out[
        f"decision_ms_median_per_action{default_suffix}"
    ]
    out["decision_speedup_batched_vs_per_action_same_predictor"] = (
        out["decision_ms_median_per_action_same_predictor"] / out["decision_ms_median_lgbm"]
    )
    out["decision_ms_median_per_action_sklearn"] = _ms(per_action_sk)[0]
    out["decision_speedup_batched_vs_sklearn_per_action"] = (
        out["decision_ms_median_per_action_sklearn"] / out["decision_ms_median_lgbm"]
    )
    out["decision_speedup_batched_vs_per_action"] = out["decision_speedup_batched_vs_sklearn_per_action"]
    # horizon 3: beam search with the transition model
    transition = TransitionModel().fit(train_ds)
    h3 = MPCDecision(
        model=models["lgbm"],
        horizon=3,
        transition=transition,
        objective="labels",
        compiled="always" if compiled is not None else "never",
    )
    h3_booster = MPCDecision(
        model=models["lgbm"], horizon=3, transition=transition, objective="labels", compiled="never"
    )
    h3_ctx = contexts[: (60 if quick else 600)]
    h3_times, h3_booster_times = [], []
    for i, ctx in enumerate(h3_ctx):
        t0 = perf()
        decide_now(h3, ctx)
        h3_times.append(perf() - t0)
        if i % 3 == 0:
            t0 = perf()
            decide_now(h3_booster, ctx)
            h3_booster_times.append(perf() - t0)
    out["decision_ms_median_h3"] = _ms(h3_times)[0]
    out["decision_ms_median_h3_booster"] = _ms(h3_booster_times)[0]
    agree, ex_times = 0, []
    ex_ctx = contexts[:: max(1, len(contexts) // (5 if quick else 20))][: 5 if quick else 20]
    for ctx in ex_ctx:
        t0 = perf()
        full = plan(
            predictors[default],
            ctx.state,
            ADAPTIVE_ACTIONS,
            horizon=3,
            transition=transition,
            beam_width=None,
        )
        ex_times.append(perf() - t0)
        agree += ADAPTIVE_ACTIONS[full.sequence[0]] == decide_now(h3, ctx).action
    out["decision_ms_h3_exhaustive"] = _ms(ex_times)[0]
    out["h3_beam_agreement"] = agree / len(ex_ctx)
    # the levels objective: exact dynamic programming over the robot states (H=2, H=3)
    level = LevelModel().fit(train_ds)
    lv_ctx = [
        context_from_state(c.state, round=1 + i % 12)
        for i, c in enumerate(contexts[: (60 if quick else 600)])
    ]
    for h in (2, 3):
        for suffix, mode in (("", "always" if compiled is not None else "never"), ("_booster", "never")):
            mod = MPCDecision(
                model=models["lgbm"], horizon=h, level_model=level, talk_rounds=12, compiled=mode
            )
            mod.prepare()
            ts = []
            for i, ctx in enumerate(lv_ctx):
                if suffix and i % 3:
                    continue
                t0 = perf()
                decide_now(mod, ctx)
                ts.append(perf() - t0)
            med, p99 = _ms(ts)
            out[f"decision_ms_median_h{h}_levels{suffix}"] = med
            out[f"decision_ms_p99_h{h}_levels{suffix}"] = p99
    dp_mod = MPCDecision(model=models["lgbm"], horizon=3, level_model=level, talk_rounds=12, compiled="never")
    dp_times, same = [], 0
    step = max(1, len(lv_ctx) // 10)
    ex_lv = set(range(0, len(lv_ctx), step)[:10])
    for i, ctx in enumerate(lv_ctx):
        table = dp_mod.level_table(ctx)
        space = robot_space(ctx.robot_state.gaze_strategy)
        start = space.index(ctx.robot_state)
        t0 = perf()
        left = dp_mod.rounds_left(ctx)
        dp = plan_levels(table, space, start, ADAPTIVE_ACTIONS, horizon=3, rounds_left=left)
        dp_times.append(perf() - t0)
        if i in ex_lv:
            ex = plan_levels_exhaustive(table, space, start, ADAPTIVE_ACTIONS, horizon=3, rounds_left=left)
            same += dp.sequence == ex.sequence
    out["dp_ms_median_h3"] = _ms(dp_times)[0]
    out["h3_levels_dp_equals_exhaustive"] = same / len(ex_lv)
    # retraining between talks: 600 new samples + 2,000 bootstrapped base rows
    new = ds.subset(test[:600])
    for name in ("lgbm", "rf"):
        adapter = Adapter(models[name], train_ds, AdaptationConfig(base_samples=2000), seed=0)
        adapter.add(new.model_inputs(), new.y)
        t0 = perf()
        adapter.adapt(0)
        out[f"retrain_s_{name}"] = perf() - t0
    for name, s in train_s.items():
        out[f"train_s_{name}"] = s
    # a sanity check that the batched and per-action paths agree on the choice
    ctx = contexts[0]
    p = models["lgbm"].predict_proba(candidate_matrix(ctx.state))
    out["per_action_agrees"] = float(
        ADAPTIVE_ACTIONS[int(np.argmax(p[:, 2] - p[:, 0]))] == _per_action(models["lgbm"], ctx.state)
    )
    if compiled is not None:  # the compiled predictor gives LightGBM's numbers exactly
        X = np.vstack([candidate_matrix(c.state) for c in contexts[:200]])
        out["lgbm_compiled_exact"] = float(
            np.array_equal(compiled.predict_proba(X), models["lgbm"].predict_proba(X))
        )
    for key, (target, kind) in TARGETS.items():
        out[f"{key}_target"] = target
        met = out[key] <= target if kind == "max" else out[key] >= target
        out[f"{key}_target_met"] = float(met and not quick)
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=1, sort_keys=True))
