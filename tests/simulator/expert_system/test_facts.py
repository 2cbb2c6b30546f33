"""Each derived fact of the expert system fires on a crafted sample and not on its near-miss."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.expert_system.engine import RuleEngine, engine_for, rules_path
from simulator.expert_system.facts import CATEGORY_FIELDS
from simulator.expert_system.language import Rule
from tests.support.paths import REPO_ROOT

# A calm sample on which no evidence rule fires: mild emotions, medium eye contact.
BASE_EMO = {"neutral": 0.5, "happy": 0.35, "sad": 0.15}
BASE_GAZE = {"contact": 0.45, "left": 0.3, "down": 0.25}


def obs(
    emotions: dict[str, float] | None = None, gaze: dict[str, float] | None = None, **kw: Any
) -> RoundObservation:
    kw.setdefault("user_speech_time", 0.4)
    return RoundObservation(emotions=emotions or dict(BASE_EMO), gaze=gaze or dict(BASE_GAZE), **kw)


def derived(
    engine: RuleEngine,
    before: RoundObservation,
    after: RoundObservation,
    robot: ExpressiveState | None = None,
    action: str = "nothing",
) -> set[str]:
    j = engine.judge(before, robot or ExpressiveState(), action, after)
    return set(j.derived())


@pytest.fixture(scope="module")
def talkative() -> RuleEngine:
    return engine_for(rules_path("talkative"))


Pair = Callable[[], tuple[RoundObservation, RoundObservation]]
Case = tuple[
    str,
    Callable[[], tuple[RoundObservation, RoundObservation]],
    Callable[[], tuple[RoundObservation, RoundObservation]],
]

CASES: list[Case] = [
    (
        "positive_emotion",
        lambda: (obs(), obs({"happy": 0.5, "neutral": 0.5})),
        lambda: (obs(), obs({"happy": 0.45, "neutral": 0.55})),
    ),
    (
        "negative_emotion",
        lambda: (obs(), obs({"sad": 0.42, "neutral": 0.58})),
        lambda: (obs(), obs({"sad": 0.36, "neutral": 0.58, "happy": 0.06})),
    ),
    (
        "neutral_emotion",
        lambda: (obs(), obs({"neutral": 0.62, "happy": 0.38})),
        lambda: (obs(), obs({"neutral": 0.56, "happy": 0.44})),
    ),
    (
        "mixed_emotion",
        lambda: (obs(), obs({"happy": 0.4, "sad": 0.3, "neutral": 0.3})),
        lambda: (obs(), obs({"happy": 0.4, "sad": 0.15, "neutral": 0.45})),
    ),
    (
        "emotion_improved",
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.45, "sad": 0.05})),
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.4, "sad": 0.1})),
    ),
    (
        "emotion_worsened",
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.25, "sad": 0.25})),
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.3, "sad": 0.2})),
    ),
    (
        "engaged",
        lambda: (obs(gaze={"contact": 0.5, "left": 0.5}), obs(gaze={"contact": 0.62, "left": 0.38})),
        lambda: (obs(gaze={"contact": 0.5, "left": 0.5}), obs(gaze={"contact": 0.58, "left": 0.42})),
    ),
    (
        "distracted",
        lambda: (obs(gaze={"contact": 0.35, "down": 0.65}), obs(gaze={"contact": 0.28, "down": 0.72})),
        lambda: (obs(gaze={"contact": 0.35, "down": 0.65}), obs(gaze={"contact": 0.32, "down": 0.68})),
    ),
    (
        "gaze_improved",
        lambda: (obs(), obs(gaze={"contact": 0.62, "down": 0.38})),
        lambda: (obs(), obs(gaze={"contact": 0.57, "down": 0.43})),
    ),
    (
        "gaze_worsened",
        lambda: (obs(), obs(gaze={"contact": 0.28, "down": 0.72})),
        lambda: (obs(), obs(gaze={"contact": 0.33, "down": 0.67})),
    ),
    (
        "averting_sideways",
        lambda: (obs(), obs(gaze={"contact": 0.38, "left": 0.32, "right": 0.3})),
        lambda: (obs(), obs(gaze={"contact": 0.42, "left": 0.3, "right": 0.28})),
    ),
    (
        "looking_down",
        lambda: (obs(), obs(gaze={"contact": 0.45, "down": 0.4, "left": 0.15})),
        lambda: (obs(), obs(gaze={"contact": 0.45, "down": 0.3, "left": 0.25})),
    ),
    ("over_talking", lambda: (obs(user_speech_time=0.8), obs()), lambda: (obs(user_speech_time=0.7), obs())),
    ("short_answer", lambda: (obs(user_speech_time=0.1), obs()), lambda: (obs(user_speech_time=0.14), obs())),
    (
        "curious_user",
        lambda: (obs(number_of_question_asked=4), obs()),
        lambda: (obs(number_of_question_asked=3), obs()),
    ),
    (
        "face_missing",
        lambda: (obs(triggered={"face_lost": 1}), obs()),
        lambda: (obs(triggered={"face_lost": 0}), obs()),
    ),
    (
        "user_comfortable",
        lambda: (obs(), obs({"happy": 0.55, "neutral": 0.45}, {"contact": 0.62, "left": 0.38})),
        lambda: (obs(), obs({"happy": 0.55, "neutral": 0.45}, {"contact": 0.55, "left": 0.45})),
    ),
    (
        "user_uncomfortable",
        lambda: (obs(), obs({"sad": 0.45, "neutral": 0.55}, {"contact": 0.25, "left": 0.75})),
        lambda: (obs(), obs({"sad": 0.45, "neutral": 0.55}, {"contact": 0.32, "left": 0.68})),
    ),
    (
        "clear_improvement",
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.45, "sad": 0.05}, {"contact": 0.62, "down": 0.38})),
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.45, "sad": 0.05}, {"contact": 0.55, "down": 0.45})),
    ),
    (
        "clear_deterioration",
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.25, "sad": 0.25}, {"contact": 0.28, "down": 0.72})),
        lambda: (obs(), obs({"neutral": 0.5, "happy": 0.25, "sad": 0.25}, {"contact": 0.35, "down": 0.65})),
    ),
    (
        "reaction_better",
        lambda: (obs(), obs(gaze={"contact": 0.62, "down": 0.38})),
        lambda: (obs(), obs(gaze={"contact": 0.57, "down": 0.43})),
    ),
    (
        "reaction_worse",
        lambda: (obs(), obs(gaze={"contact": 0.28, "down": 0.72})),
        lambda: (obs(), obs(gaze={"contact": 0.33, "down": 0.67})),
    ),
    (
        "missed_adaptation",
        lambda: (obs(), obs({"sad": 0.45, "neutral": 0.55})),
        lambda: (obs(), obs({"sad": 0.38, "neutral": 0.56, "happy": 0.06})),
    ),
]


def test_base_sample_is_calm(talkative: RuleEngine) -> None:
    """The crafted base sample derives nothing but the robot context; its label is neutral."""
    j = talkative.judge(obs(), ExpressiveState(), "nothing", obs())
    assert set(j.derived()) == {"robot_idle"}
    assert j.label == "neutral"


@pytest.mark.parametrize("fact,hit,miss", CASES, ids=[c[0] for c in CASES])
def test_fact_fires_and_near_miss_does_not(talkative: RuleEngine, fact: str, hit: Pair, miss: Pair) -> None:
    before, after = hit()
    assert fact in derived(talkative, before, after)
    before, after = miss()
    assert fact not in derived(talkative, before, after)


_ATTR = {
    "volume": "volume",
    "speech_rate": "speech_rate",
    "pitch": "pitch",
    "gesture": "gesture_style",
    "movements": "movements",
    "robot_gaze": "gaze",
    "strategy": "gaze_strategy",
}


def _robot(field: str, value: str) -> ExpressiveState:
    attr = _ATTR[field]
    v: Any = (value == "on") if field in ("movements", "robot_gaze") else value
    return ExpressiveState(**{attr: v})


def _context_rules() -> list[tuple[str, Rule]]:
    out = []
    for persona in ("talkative", "reserved", "anxious"):
        for r in engine_for(rules_path(persona)).rules.rules:
            p = r.patterns[0]
            if r.priority == 20 and len(r.patterns) == 1 and p.kinds == ("sample",) and len(p.tests) == 2:
                out.append((persona, r))
    return out


CONTEXT = _context_rules()


def test_every_persona_has_context_rules_for_every_action() -> None:
    from framework.interaction.expressive_state import ADAPTIVE_ACTIONS

    for persona in ("talkative", "reserved", "anxious"):
        actions = {r.patterns[0].tests[0].values[0] for p, r in CONTEXT if p == persona}
        assert actions == set(ADAPTIVE_ACTIONS) - {"nothing"}


@pytest.mark.parametrize("persona,rule", CONTEXT, ids=[f"{p}-{r.name}" for p, r in CONTEXT])
def test_context_rule_fires_on_its_state_and_not_on_another(persona: str, rule: Rule) -> None:
    """Robot-context rules (action in a robot state): hit in a listed state, miss in another."""
    engine = engine_for(rules_path(persona))
    action_test, state_test = rule.patterns[0].tests
    action = str(action_test.values[0])
    field = state_test.field
    fired = engine.judge(obs(), _robot(field, str(state_test.values[0])), action, obs()).fired
    assert rule in fired
    others = [v for v in CATEGORY_FIELDS[field] if v not in state_test.values]
    if others:
        fired = engine.judge(obs(), _robot(field, others[0]), action, obs()).fired
        assert rule not in fired
    fired = engine.judge(obs(), _robot(field, str(state_test.values[0])), "nothing", obs()).fired
    assert rule not in fired


def test_labels_follow_the_evidence(talkative: RuleEngine) -> None:
    calm = ExpressiveState(gesture_style="calm")
    better = obs({"neutral": 0.45, "happy": 0.55}, {"contact": 0.65, "down": 0.35})
    worse = obs({"neutral": 0.5, "sad": 0.5}, {"contact": 0.2, "left": 0.8})
    good = talkative.judge(obs(), calm, "gesture_vivid", better)
    assert good.label == "good" and good.deciding is not None
    bad = talkative.judge(obs(), ExpressiveState(volume="high"), "louder", worse)
    assert bad.label == "bad"
    assert "robot_too_loud" in bad.derived()
    assert talkative.judge(obs(), ExpressiveState(), "nothing", obs()).label == "neutral"


def test_paper_notation_rule_with_emotion_facts() -> None:
    """The paper's mixed-emotion rule, verbatim in spirit, on emotion facts (quoted names)."""
    from simulator.expert_system.language import parse_rules

    rf = parse_rules(
        """
rule positive_emotion priority 10: all('emotion' & 'happy' & share >= 0.5) then emit positive_emotion
rule negative_emotion priority 10: all('emotion' & 'sad' & share >= 0.7) then emit negative_emotion
rule neutral_emotion priority 10: all('emotion' & 'neutral' & share >= 0.7) then emit neutral_emotion
rule mixed priority 15:
    all('emotion' & 'happy'|'surprise'|'neutral', 'emotion' & 'sad'|'fear'|'angry'|'neutral',
        none('positive_emotion'|'negative_emotion'|'neutral_emotion'))
    then emit mixed_emotion
rule is_mixed priority 90: all(mixed_emotion) then label bad
rule default priority 99: all(sample) then label neutral
""",
        "paper.rules",
    )
    eng = RuleEngine(rf, "paper")
    j = eng.judge(obs(), ExpressiveState(), "nothing", obs({"happy": 0.4, "sad": 0.6}))
    assert j.label == "bad" and "mixed_emotion" in j.derived()
    j = eng.judge(obs(), ExpressiveState(), "nothing", obs({"happy": 0.6, "sad": 0.4}))
    # none() sees positive_emotion, emitted at an earlier level, so mixed_emotion does not fire
    assert j.label == "neutral" and "mixed_emotion" not in j.derived()


_CONTENTION = """
import random, sys, threading
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.expert_system.engine import engine_for, rules_path

rng = random.Random(3)

def shares(names):
    a, b = rng.sample(names, 2)
    return {a: 0.6, b: 0.4}

cases = [(RoundObservation(emotions=shares(EMOTIONS), gaze=shares(GAZE_DIRECTIONS)),
          rng.choice(ADAPTIVE_ACTIONS),
          RoundObservation(emotions=shares(EMOTIONS), gaze=shares(GAZE_DIRECTIONS))) for _ in range(60)]
engine = engine_for(rules_path("talkative"))
expected = [engine.judge(b, ExpressiveState(), a, af).label for b, a, af in cases]
results, errors = {}, []
start = threading.Barrier(4)

def worker(k):
    try:
        start.wait(timeout=60)
        eng = engine_for(rules_path("talkative"))
        results[k] = [[eng.judge(b, ExpressiveState(), a, af).label for b, a, af in cases] for _ in range(3)]
    except BaseException as exc:
        errors.append(repr(exc))

threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
sys.setswitchinterval(1e-6)  # switch threads between almost every bytecode: real contention
for t in threads:
    t.start()
for t in threads:
    t.join(timeout=120)
assert not errors, errors
assert all(run == expected for k in range(4) for run in results[k]), "labels differ under threads"
print("ok")
"""


def test_engine_is_safe_under_real_thread_contention() -> None:
    """Four threads judging with the same cached engine at once give exactly the sequential labels.

    durable_rules' C core is not thread-safe: without the engine's lock this corrupts the shared
    session (error 309, 'Invalid rule context', or a segfault), so it runs in a child process.
    """
    import subprocess
    import sys

    root = REPO_ROOT
    proc = subprocess.run(
        [sys.executable, "-c", _CONTENTION], cwd=root, capture_output=True, text=True, timeout=240
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
