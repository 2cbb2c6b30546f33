"""Built-in actions on the simulated Pepper: registry, parameter schemas, state bounds, timing
of speech and answers, and the backend's events."""

from __future__ import annotations

from collections.abc import Coroutine
from typing import Any

import jsonschema
import pytest

import actions
from actions import ACTIONS, Action, ActionContext, get_action, register_action
from framework.core.bus import EventBus
from framework.core.clock import VirtualClock
from framework.core.errors import ConfigError
from framework.core.events import (
    ActionExecuted,
    EmotionSample,
    Event,
    FaceFound,
    FaceLost,
    GazeSample,
    HeadMoved,
    Message,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
    SilenceDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, SPEECH_RATE_WPM, ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.live.participant import SimulatedParticipant
from simulator.live.pepper import SimulatedPepper, speech_duration
from simulator.user.simulated_user import SimulatedUser, TimedEvent

BASIC = ("say", "ask", "wait", "gesture", "animation", "gaze_strategy", "look_at")


class ScriptedUser(SimulatedUser):
    """A test user with a fixed answer; records what the robot passed to it."""

    persona = "test"

    def __init__(self, answer: list[TimedEvent] | None = None) -> None:
        self.calls: list[tuple[str, ExpressiveState, str | None]] = []
        self.talks: list[tuple[int, str]] = []
        self._answer = (
            answer
            if answer is not None
            else [
                (0.5, SpeechStarted()),
                (1.0, GazeSample(direction="left")),
                (2.0, EmotionSample(emotion="happy")),
                (3.0, SpeechEnded(duration=2.5, text="fine")),
                (4.5, SilenceDetected(duration=1.5)),
            ]
        )

    def start_talk(self, talk: int, gaze_strategy: str) -> None:
        self.talks.append((talk, gaze_strategy))

    def answer(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        self.calls.append((prompt, robot, action))
        return list(self._answer)

    def judge(
        self, before: RoundObservation, robot_before: ExpressiveState, action: str, after: RoundObservation
    ) -> str:
        return "good" if action == "louder" else "bad"


def drive(body: Any, user: SimulatedUser | None = None, until: float = 60.0) -> tuple[list[Message], Any]:
    """Run ``body(ctx)`` on a fresh simulated Pepper; returns every bus message and its result."""
    clock = VirtualClock()

    async def main() -> tuple[list[Message], Any]:
        bus = EventBus(clock)
        seen: list[Message] = []
        bus.on("#", seen.append)
        await bus.start()
        robot = SimulatedPepper()
        await robot.setup(bus, clock)
        participant = SimulatedParticipant(user or ScriptedUser())
        await participant.setup(bus, clock)
        ctx = ActionContext(robot=robot, bus=bus, clock=clock)
        result = await body(ctx)
        await clock.sleep(until)
        await participant.shutdown()
        await robot.shutdown()
        await bus.stop()
        return seen, result

    return clock.run(main())


def events_of(messages: list[Message], kind: type[Event]) -> list[tuple[float, Any]]:
    return [(round(m.time, 6), m.event) for m in messages if isinstance(m.event, kind)]


def execute(name: str, params: dict[str, Any] | None = None) -> Any:
    async def body(ctx: ActionContext) -> Any:
        return await get_action(name).execute(ctx, params or {})

    return body


# ----------------------------------------------------------------------------- registry & schemas
def test_every_builtin_is_registered() -> None:
    names = set(ACTIONS)
    assert set(BASIC) <= names
    assert set(ADAPTIVE_ACTIONS) <= names
    adaptive = {n for n, cls in ACTIONS.items() if cls.adaptive}
    assert adaptive >= set(ADAPTIVE_ACTIONS)
    assert not adaptive & set(BASIC)
    assert set(actions.ADAPTIVE_ACTION_CLASSES) == set(ADAPTIVE_ACTIONS)


@pytest.mark.parametrize("name", BASIC + ADAPTIVE_ACTIONS)
def test_parameter_schemas_are_valid_json_schema(name: str) -> None:
    cls = ACTIONS.get(name)
    jsonschema.Draft202012Validator.check_schema(cls.parameters)
    assert cls.parameters["type"] == "object"
    assert cls.parameters.get("additionalProperties") is False
    assert cls.description


@pytest.mark.parametrize(
    ("name", "params", "valid"),
    [
        ("say", {"text": "Hello"}, True),
        ("say", {}, False),
        ("say", {"text": 3}, False),
        ("say", {"text": "Hi", "loud": True}, False),
        ("ask", {"text": "Why?"}, True),
        ("wait", {"seconds": 1.5}, True),
        ("wait", {"seconds": -1}, False),
        ("wait", {"seconds": "2"}, False),
        ("gesture", {"name": "wave"}, True),
        ("animation", {"name": "nod"}, True),
        ("gaze_strategy", {"strategy": "stare"}, True),
        ("gaze_strategy", {"strategy": "glare"}, False),
        ("look_at", {}, True),
        ("look_at", {"yaw": 0.3, "pitch": -0.2}, True),
        ("look_at", {"yaw": 9.0}, False),
        ("louder", {}, True),
        ("louder", {"by": 2}, False),
    ],
)
def test_parameters_are_checked_by_the_declared_schema(
    name: str, params: dict[str, Any], valid: bool
) -> None:
    validator = jsonschema.Draft202012Validator(ACTIONS.get(name).parameters)
    assert validator.is_valid(params) is valid


def test_registry_rejects_duplicates_and_unknown_names() -> None:
    class Again(Action):
        name = "say"

        async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
            return None

    with pytest.raises(ConfigError, match="already registered"):
        register_action(Again)
    with pytest.raises(ConfigError, match="unknown action 'teleport'"):
        get_action("teleport")

    class Nameless(Action):
        async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
            return None

    with pytest.raises(ConfigError, match="non-empty 'name'"):
        register_action(Nameless)


# ----------------------------------------------------------------------------- state bounds
@pytest.mark.parametrize(
    ("action", "attr", "limit"),
    [
        ("louder", "volume", "high"),
        ("quieter", "volume", "low"),
        ("faster", "speech_rate", "high"),
        ("slower", "speech_rate", "low"),
        ("pitch_higher", "pitch", "high"),
        ("pitch_lower", "pitch", "low"),
    ],
)
def test_adaptive_actions_stay_within_bounds(action: str, attr: str, limit: str) -> None:
    async def body(ctx: ActionContext) -> list[str]:
        values = []
        for _ in range(4):
            state = await get_action(action).execute(ctx, {})
            values.append(getattr(state, attr))
        return values

    messages, values = drive(body, until=0)
    assert values == [limit] * 4  # one step from normal reaches the bound, then it stays
    assert getattr(ExpressiveState(), attr) == "normal"
    changes = events_of(messages, RobotStateChanged)
    assert [e.cause for _, e in changes] == ["setup"] + [action] * 4
    assert all(e.state[attr] == limit for _, e in changes[1:])
    executed = events_of(messages, ActionExecuted)
    assert [(e.name, e.adaptive) for _, e in executed] == [(action, True)] * 4


@pytest.mark.parametrize("action", ADAPTIVE_ACTIONS)
def test_each_adaptive_action_changes_state_as_defined_once(action: str) -> None:
    starts = (
        ExpressiveState(
            volume="low", speech_rate="low", pitch="low", gesture_style="calm", movements=False, gaze=False
        ),
        ExpressiveState(
            volume="high",
            speech_rate="high",
            pitch="high",
            gesture_style="vivid",
            movements=True,
            gaze=True,
            gaze_strategy="stare",
        ),
    )

    async def body(ctx: ActionContext) -> list[ExpressiveState]:
        out = []
        for start in starts:
            await ctx.robot.set_state(start)
            out.append(await get_action(action).execute(ctx, {}))
        return out

    _, states = drive(body, until=0)
    assert states == [start.apply(action) for start in starts]
    changed = [after != before for before, after in zip(starts, states, strict=True)]
    assert any(changed) is (action != "nothing")
    assert [s.gaze_strategy for s in states] == [s.gaze_strategy for s in starts]


# ----------------------------------------------------------------------------- speech and answers
def test_speech_duration_depends_on_words_and_rate() -> None:
    text = "Tell me about a project you are proud of."
    words = len(text.split())
    normal = speech_duration(text, "normal")
    assert normal == pytest.approx(words * 60 / SPEECH_RATE_WPM["normal"] + 0.25)
    assert speech_duration(text, "low") > normal > speech_duration(text, "high")
    assert speech_duration(text + " " + text, "normal") > normal
    assert speech_duration("Hi", "high") >= 0.4


def test_say_speaks_for_its_duration_in_virtual_time() -> None:
    text = "Hello and welcome to this interview."
    messages, duration = drive(execute("say", {"text": text}), until=0)
    assert duration == pytest.approx(speech_duration(text))
    started = events_of(messages, RobotSpeechStarted)
    finished = events_of(messages, RobotSpeechFinished)
    assert [(e.text, e.question) for _, e in started] == [(text, False)]
    assert finished[0][0] - started[0][0] == pytest.approx(duration)
    assert not events_of(messages, SpeechStarted)  # a statement gets no answer


def test_slower_speech_takes_longer() -> None:
    async def body(ctx: ActionContext) -> tuple[float, float]:
        a = await get_action("say").execute(ctx, {"text": "one two three four five six"})
        await get_action("slower").execute(ctx, {})
        b = await get_action("say").execute(ctx, {"text": "one two three four five six"})
        return a, b

    _, (a, b) = drive(body, until=0)
    assert b == pytest.approx(a * SPEECH_RATE_WPM["normal"] / SPEECH_RATE_WPM["low"])


def test_ask_publishes_the_users_answer_at_its_times() -> None:
    user = ScriptedUser()
    text = "What are your strengths?"
    messages, duration = drive(execute("ask", {"text": text}), user=user)
    end = round(events_of(messages, RobotSpeechFinished)[0][0], 6)
    assert events_of(messages, RobotSpeechStarted)[0][1].question is True
    perception = [
        (round(m.time - end, 6), type(m.event).__name__)
        for m in messages
        if m.topic.startswith("perception/") and not isinstance(m.event, FaceFound | FaceLost)
    ]
    assert perception == [
        (0.5, "SpeechStarted"),
        (1.0, "GazeSample"),
        (2.0, "EmotionSample"),
        (3.0, "SpeechEnded"),
        (4.5, "SilenceDetected"),
    ]
    assert user.calls == [(text, ExpressiveState(), None)]
    assert all(m.topic.startswith("perception/sim/") for m in messages if m.topic.startswith("perception"))


def test_the_adaptive_action_since_the_last_answer_reaches_the_user() -> None:
    user = ScriptedUser()

    async def body(ctx: ActionContext) -> None:
        ask = get_action("ask")
        await ask.execute(ctx, {"text": "Q1?"})
        await ctx.clock.sleep(10)
        await get_action("louder").execute(ctx, {})
        await ask.execute(ctx, {"text": "Q2?"})
        await ctx.clock.sleep(10)
        await ask.execute(ctx, {"text": "Q3?"})

    drive(body, user=user)
    assert [(p, s.volume, a) for p, s, a in user.calls] == [
        ("Q1?", "normal", None),
        ("Q2?", "high", "louder"),
        ("Q3?", "high", None),
    ]


def test_a_new_question_cancels_the_unfinished_answer_and_shutdown_cancels_all() -> None:
    long_answer: list[TimedEvent] = [(float(t), GazeSample()) for t in range(0, 100, 10)]
    long_answer.append((100.0, SilenceDetected()))
    user = ScriptedUser(long_answer)

    async def body(ctx: ActionContext) -> None:
        await get_action("ask").execute(ctx, {"text": "First?"})
        await ctx.clock.sleep(25)  # three samples (0, 10, 20) of the first answer
        await get_action("ask").execute(ctx, {"text": "Second?"})
        await ctx.clock.sleep(15)  # two samples of the second answer, then shutdown

    messages, _ = drive(body, user=user, until=0)
    assert len(events_of(messages, GazeSample)) == 3 + 2
    assert not events_of(messages, SilenceDetected)


def test_the_robot_knows_nothing_of_the_user_who_perceives_it_on_the_bus() -> None:
    """The simulated Pepper holds no user; the participant learns the robot's state and actions
    from the bus alone, and a new talk forgets the pending action."""
    user = ScriptedUser()
    assert not hasattr(SimulatedPepper(), "user")

    async def body(ctx: ActionContext) -> None:
        robot = ctx.robot
        await robot.set_state(ExpressiveState(gaze_strategy="stare", pitch="low"), cause="talk_start")
        await get_action("louder").execute(ctx, {})
        await get_action("ask").execute(ctx, {"text": "Q1?"})

    drive(body, user=user)
    assert user.calls == [
        ("Q1?", ExpressiveState(gaze_strategy="stare", pitch="low", volume="high"), "louder")
    ]


def test_the_simulated_user_judges_decisions_through_the_episode() -> None:
    from framework.decision.episode import Episode
    from framework.decision.module import Decision

    episode = Episode(judge=ScriptedUser().judge_feedback)
    episode.observed(RoundObservation())
    for action in ("louder", "quieter"):
        episode.decided(episode.context(ExpressiveState()), Decision(action=action))
    scored = episode.observed(RoundObservation(emotions={"happy": 1.0}))
    assert [(r.decision.action, r.feedback.label if r.feedback else None) for r in scored] == [
        ("louder", "good"),
        ("quieter", "bad"),
    ]
    assert all(r.feedback is not None and r.feedback.reward == pytest.approx(5.5 - 4.0) for r in scored)


def test_gaze_strategy_and_look_at() -> None:
    async def body(ctx: ActionContext) -> str:
        await get_action("gaze_strategy").execute(ctx, {"strategy": "random"})
        await get_action("look_at").execute(ctx, {"yaw": 0.4, "pitch": -0.1})
        return ctx.robot.state.gaze_strategy

    messages, strategy = drive(body, until=0)
    assert strategy == "random"
    assert events_of(messages, RobotStateChanged)[-1][1].cause == "gaze_strategy:random"
    assert [(e.yaw, e.pitch) for _, e in events_of(messages, HeadMoved)] == [(0.4, -0.1)]


def test_unknown_adaptive_action_publishes_nothing() -> None:
    async def body(ctx: ActionContext) -> None:
        with pytest.raises(ValueError):
            await ctx.robot.apply_adaptive("teleport")

    messages, _ = drive(body, until=0)
    assert not events_of(messages, ActionExecuted)


def run_virtual(coro: Coroutine[Any, Any, Any]) -> Any:
    return VirtualClock().run(coro)


def test_pepper_needs_setup() -> None:
    async def main() -> None:
        await SimulatedPepper().say("hello")

    with pytest.raises(RuntimeError, match="setup"):
        run_virtual(main())
