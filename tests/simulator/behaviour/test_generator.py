"""The generator: Markov gaze, emotion model, persona preferences, individuals, event contract."""

from __future__ import annotations

import statistics
from typing import Any

import pytest

from framework.core.events import GAZE_DIRECTIONS, EmotionSample, GazeSample, SilenceDetected
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.observation import observe_round
from framework.interaction.reward import PAPER_REWARD
from simulator.batch.talk import observe_answer
from simulator.behaviour.emotion_model import emotion_distribution
from simulator.behaviour.gaze_model import gaze_chain, target_contact
from simulator.behaviour.persona import list_personas, load_persona
from simulator.user.persona_user import create_user


def test_shipped_personas() -> None:
    assert set(list_personas()) >= {"talkative", "reserved", "anxious"}
    talk, res = load_persona("talkative"), load_persona("reserved")
    assert talk.talkativeness > res.talkativeness


@pytest.mark.parametrize("strategy", ["human", "stare", "random"])
def test_gaze_chain_is_stochastic_and_hits_its_target(strategy: str) -> None:
    g = load_persona("talkative").gaze
    chain = gaze_chain(g, strategy, True, 0.0)
    for row in chain.matrix:
        assert abs(sum(row) - 1.0) < 1e-9 and min(row) >= 0.0
    pi = chain.stationary()
    assert abs(pi[0] - round(target_contact(g, strategy, True, 0.0), 2)) < 1e-3
    # interviewees avert mostly sideways
    side = pi[GAZE_DIRECTIONS.index("left")] + pi[GAZE_DIRECTIONS.index("right")]
    assert side > pi[GAZE_DIRECTIONS.index("up")] + pi[GAZE_DIRECTIONS.index("diagonal")]


def test_people_avert_more_when_the_robot_stares() -> None:
    g = load_persona("talkative").gaze
    human = gaze_chain(g, "human", True, 0.0).stationary()[0]
    stare = gaze_chain(g, "stare", True, 0.0).stationary()[0]
    rnd = gaze_chain(g, "random", True, 0.0).stationary()[0]
    assert stare < rnd < human
    assert gaze_chain(g, "human", True, 1.0).stationary()[0] > human  # pleased -> more contact


def test_mood_shifts_emotions() -> None:
    e = load_persona("talkative").emotions
    sad, happy = emotion_distribution(e, -1.0), emotion_distribution(e, 1.0)
    from framework.core.events import EMOTIONS

    hi, ang = EMOTIONS.index("happy"), EMOTIONS.index("angry")
    assert happy[hi] > sad[hi] and happy[ang] < sad[ang]


def _rounds(
    persona: str, robot: ExpressiveState, n: int = 40, strategy: str = "human"
) -> tuple[float, float]:
    """Mean positive-emotion share and contact share over n answers in a fixed robot state."""
    pos, contact = [], []
    for seed in range(n):
        u = create_user(persona, seed=seed)
        u.start_talk(0, strategy)
        u.answer("q", robot, None)
        o = observe_answer(u.answer("q", robot, "nothing"))
        pos.append(o.emotions.get("happy", 0.0) + o.emotions.get("surprise", 0.0))
        contact.append(o.gaze.get("contact", 0.0))
    return statistics.mean(pos), statistics.mean(contact)


def test_preferred_state_raises_positive_emotion_and_contact() -> None:
    p = load_persona("talkative")
    liked = p.preferred_state()
    disliked = ExpressiveState(
        volume="low", speech_rate="low", pitch="high", gesture_style="calm", movements=False, gaze=False
    )
    assert p.comfort(liked) == 1.0 and p.comfort(disliked) < 0
    pos_l, con_l = _rounds("talkative", liked)
    pos_d, con_d = _rounds("talkative", disliked)
    assert pos_l > pos_d + 0.2 and con_l > con_d + 0.1


def test_preferred_actions_earn_reward_and_good_labels() -> None:
    """Moving towards the persona's preferences earns a positive Eq. 1 reward on average."""
    start = ExpressiveState(gesture_style="calm", movements=False)
    rewards: dict[str, list[float]] = {"gesture_vivid": [], "movements_off": []}
    labels: dict[str, list[str]] = {"gesture_vivid": [], "movements_off": []}
    for seed in range(40):
        for action in rewards:
            u = create_user("talkative", seed=seed)
            u.start_talk(0, "human")
            state = start if action == "gesture_vivid" else ExpressiveState()
            before = observe_answer(u.answer("q", state, None))
            after = observe_answer(u.answer("q", state.apply(action), action))
            rewards[action].append(PAPER_REWARD(before, after))
            labels[action].append(u.judge(before, state, action, after))
    assert statistics.mean(rewards["gesture_vivid"]) > 1.0 > -1.0 > statistics.mean(rewards["movements_off"])
    assert labels["gesture_vivid"].count("good") > 20 and labels["movements_off"].count("bad") > 20


def test_individuals_deviate_from_their_persona() -> None:
    p = load_persona("talkative")
    devs = [p.sample_individual(s) for s in range(20)]
    assert all(d.deviations for d in devs)
    assert any(d.preferences["gesture"].level != "vivid" for d in devs)  # e.g. dislikes vivid gestures
    assert p.sample_individual(3) == p.sample_individual(3)
    a, b = create_user("talkative", individual=3), create_user("talkative")
    assert a.individual == "3" and b.individual == ""
    assert a.profile.preferences != b.profile.preferences


def test_answer_events_follow_the_contract() -> None:
    u = create_user("talkative", seed=5)
    u.start_talk(0, "stare")
    events = u.answer("Tell me about yourself.", ExpressiveState(gaze_strategy="stare"), None)
    times = [t for t, _ in events]
    assert times == sorted(times) and times[0] >= 0.0
    assert isinstance(events[-1][1], SilenceDetected)
    assert sum(isinstance(e, GazeSample) for _, e in events) > 10
    assert sum(isinstance(e, EmotionSample) for _, e in events) >= 3
    obs = observe_round(events, times[-1])
    assert obs.silence_detected == 1 and 0 < obs.user_speech_time <= 1
    assert abs(sum(obs.emotions.values()) - 1) < 1e-9 and len(obs.emotions) <= 3


def test_answer_does_not_depend_on_the_prompt_text() -> None:
    a, b = create_user("anxious", seed=9), create_user("anxious", seed=9)
    a.start_talk(0, "random")
    b.start_talk(0, "random")
    r = ExpressiveState(gaze_strategy="random")
    for i, action in enumerate([None, "louder", "slower", "nothing"]):
        state = r if action is None else r.apply(action)
        assert a.answer(f"question {i}", state, action) == b.answer("something else entirely", state, action)


def test_observation_is_noisy_so_models_cannot_be_perfect() -> None:
    """The same latent situation gives different observations (seeded noise)."""
    shares = set()
    for seed in range(10):
        u = create_user("talkative", seed=seed)
        u.start_talk(0, "human")
        shares.add(round(observe_answer(u.answer("q", ExpressiveState(), None)).gaze.get("contact", 0), 3))
    assert len(shares) > 5


def test_an_individual_who_dislikes_vivid_gestures_is_judged_by_their_reactions() -> None:
    """Individual 33 of talkative prefers calm gestures: vivid gestures now earn negative reward
    and bad labels, although the persona (and its rule file) likes them."""
    person = load_persona("talkative").sample_individual(33)
    assert person.deviations == ("gesture: vivid -> calm",)
    start = ExpressiveState(gesture_style="calm")
    results: dict[str, tuple[list[float], list[str]]] = {}
    for who, individual in (("persona", None), ("individual", 33)):
        rewards, labels = [], []
        for seed in range(40):
            u = create_user("talkative", individual=individual, seed=seed)
            u.start_talk(0, "human")
            before = observe_answer(u.answer("q", start, None))
            after = observe_answer(u.answer("q", start.apply("gesture_vivid"), "gesture_vivid"))
            rewards.append(PAPER_REWARD(before, after))
            labels.append(u.judge(before, start, "gesture_vivid", after))
        results[who] = (rewards, labels)
    assert statistics.mean(results["persona"][0]) > 1.0
    assert statistics.mean(results["individual"][0]) < -0.5
    persona_labels, individual_labels = results["persona"][1], results["individual"][1]
    assert persona_labels.count("good") > 30 and persona_labels.count("bad") < 3
    assert individual_labels.count("bad") > 15 and individual_labels.count("good") < 10


# --------------------------------------------------------------------------- look-ahead personas
LOOK_AHEAD = ("lively", "steady", "contrast")
SINGLE_STEPS = ADAPTIVE_ACTIONS[1:]  # every action but "nothing"


def test_look_ahead_personas_are_traps_for_a_greedy_step() -> None:
    """From the robot's default state, no single change is as good as the best state two changes
    away (lively: stay put; contrast: 'quieter' leads to a local optimum); steady pays a change
    penalty that exceeds any one-step gain; the shipped personas are additive (greedy optimal)."""
    start = ExpressiveState()
    for name in ("talkative", "reserved", "anxious"):
        assert load_persona(name).additive and not load_persona(name).reaction.get("change_penalty")
    lively = load_persona("lively")
    best = lively.preferred_state()
    assert (best.gesture_style, best.speech_rate) == ("vivid", "high")
    assert max(lively.comfort(start.apply(a)) for a in SINGLE_STEPS) <= lively.comfort(start)
    assert lively.comfort(start.apply("faster").apply("gesture_vivid")) == lively.comfort(best)
    contrast = load_persona("contrast")
    best = contrast.preferred_state()
    assert (best.volume, best.gesture_style) == ("high", "vivid")
    greedy = max(SINGLE_STEPS, key=lambda a: contrast.comfort(start.apply(a)))
    assert greedy == "quieter"
    low = start.apply("quieter")
    assert max(contrast.comfort(low.apply(a)) for a in SINGLE_STEPS) <= contrast.comfort(low)
    assert contrast.comfort(start.apply("louder").apply("gesture_vivid")) > contrast.comfort(low) + 0.3
    steady = load_persona("steady")
    gain = steady.reaction["comfort_gain"]
    assert all(
        gain * (steady.comfort(start.apply(a)) - steady.comfort(start)) < steady.reaction["change_penalty"]
        for a in SINGLE_STEPS
    )
    from simulator.behaviour.generator import Generator

    g = Generator(steady)
    assert g.quality(start, start.apply("movements_off"), "movements_off") < 0  # the change costs now


def test_non_monotone_values_and_interactions_are_validated(tmp_path: Any) -> None:
    from framework.core.errors import ValidationError
    from simulator.behaviour.persona import PERSONA_DIR, load_persona_file

    text = (PERSONA_DIR / "contrast.yaml").read_text()
    cases = {
        "both": text.replace("volume: {values:", "volume: {level: low, values:"),
        "tie": text.replace("{low: 0.5, normal: -0.3, high: 0.0}", "{low: 0.5, normal: -0.3, high: 0.5}"),
        "range": text.replace("{low: 0.5, normal: -0.3, high: 0.0}", "{low: 1.5, normal: -0.3, high: 0.0}"),
        "one": text.replace("when: {volume: high, gesture: vivid}", "when: {volume: high}"),
        "level": text.replace("when: {volume: high, gesture: vivid}", "when: {volume: loud, gesture: vivid}"),
    }
    for what, bad in cases.items():
        path = tmp_path / f"{what}.yaml"
        path.write_text(bad)
        with pytest.raises(ValidationError) as err:
            load_persona_file(path)
        assert f"{path}:" in str(err.value), what
    ind = load_persona("contrast").sample_individual(5)
    assert ind.interactions == load_persona("contrast").interactions  # kept for individuals


@pytest.mark.parametrize("name", LOOK_AHEAD)
def test_look_ahead_rule_files_are_readable_and_have_no_dead_rules(name: str) -> None:
    from simulator.expert_system.engine import rules_path
    from simulator.expert_system.language import load_rules

    rf = load_rules(rules_path(name))
    assert 78 <= len(rf.rules) <= 90  # comparable to the shipped 78-85
    assert rf.dead_rules() == []
    user = create_user(name, seed=1)
    user.start_talk(0, "human")
    state = ExpressiveState()
    before = observe_answer(user.answer("q", state, None))
    after = observe_answer(user.answer("q", state.apply("faster"), "faster"))
    assert user.judge(before, state, "faster", after) in ("good", "bad", "neutral")
