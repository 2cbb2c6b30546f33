"""One simulated user, two paths: the job interview through the bus (simulated Pepper + planner)
and the batch simulation (simulate_talk) give the same per-round samples for the same seed and
the same actions."""

from __future__ import annotations

import pytest

from framework.app.session import SessionConfig, run_session
from framework.decision.module import Decision, DecisionContext
from framework.interaction.observation import RoundObservation
from simulator.batch.talk import simulate_talk
from simulator.user.persona_user import create_user
from tests.support.paths import INTERVIEW

ACTIONS = [
    "louder",
    "gesture_vivid",
    "nothing",
    "slower",
    "gaze_off",
    "pitch_higher",
    "movements_off",
    "quieter",
    "gesture_calm",
    "faster",
    "gaze_on",
    "movements_on",
]


def _close(a: RoundObservation, b: RoundObservation) -> None:
    da, db = a.to_dict(), b.to_dict()
    for key in ("number_of_question_asked", "silence_detected", "triggered", "emotions", "gaze"):
        if isinstance(da[key], dict):
            for k in da[key]:
                assert da[key][k] == pytest.approx(db[key][k], abs=1e-9), (key, k)
        else:
            assert da[key] == db[key], key
    for key in ("time_from_last_question", "time_from_last_event", "user_speech_time"):
        assert da[key] == pytest.approx(db[key], abs=1e-6), key


@pytest.mark.parametrize("seed,strategy,persona", [(3, "stare", "talkative"), (8, "human", "anxious")])
def test_live_run_equals_batch_simulation(seed: int, strategy: str, persona: str) -> None:
    if not INTERVIEW.exists():
        pytest.skip("job interview script not available")
    live = run_session(
        SessionConfig(
            script=INTERVIEW,
            seed=seed,
            decision="fixed",
            decision_options={"actions": ACTIONS},
            talks=1,
            persona=persona,
            gaze_strategy=strategy,
            transcript=False,
        )
    )
    assert live.ok, live.talks[0].error
    talk = live.talks[0]
    assert len(talk.rounds) == 13 and len(talk.decisions) == 12

    it = iter(ACTIONS)

    def policy(ctx: DecisionContext) -> Decision:
        return Decision(action=next(it))

    batch = simulate_talk(create_user(persona, None, seed), policy, rounds=12, gaze_strategy=strategy)
    _close(talk.rounds[0].observation, batch[0].before)
    for rec, dec, sample in zip(talk.rounds[1:], talk.decisions, batch, strict=True):
        assert dec.decision.action == sample.action
        assert dec.context.robot_state == sample.robot_before
        _close(rec.observation, sample.after)
        assert dec.feedback is not None
        assert dec.feedback.label == sample.label
        assert dec.feedback.reward == pytest.approx(sample.reward, abs=1e-5)
