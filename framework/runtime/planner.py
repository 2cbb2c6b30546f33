"""The behavior planner: runs an :class:`~framework.dsl.script.ActivityScript` on a robot.

One coroutine per step kind (``_s_say``, ``_s_ask``, ...). The planner uses only the clock for
waiting, the bus for events and :func:`framework.interaction.action.get_action` for everything the robot does.

**Rounds.** An ``ask`` step executes the ``ask`` action (the robot speaks the question with
``question=True``). The round starts when the action returns (the robot has finished asking):
the planner publishes ``RoundStarted`` and collects every perception event from then until the
user's ``SilenceDetected`` (or until the step's ``timeout``, default 60 s of clock time, when
the round is recorded with ``timed_out=True`` and what was observed so far). The events form
the round's :class:`~framework.interaction.observation.RoundObservation` (``observe_round``), published in
``RoundEnded``. Rounds are numbered from 0 per talk.

**Decisions.** The talk's rounds and decisions are an :class:`~framework.decision.episode.Episode`
(the round semantics shared with the simulator's batch talks and its Gymnasium environment). A
``decide`` step takes the episode's decision context (the last round's observation and the
robot's current expressive state), awaits ``decision.decide``, publishes ``DecisionMade`` and
executes the chosen adaptive action. When the next round ends, the episode scores the decision
once: reward of Eq. 1 (``reward(before, after)``) and the label of the run's ``judge`` (the
simulated user's expert system in simulation; None on real robots); the planner publishes
``FeedbackScored`` and calls ``decision.feedback``. If ``decide`` raises or returns a
non-candidate, the planner logs the error (``LogMessage`` level ``error``) and applies
``nothing`` (or the first candidate), so a failing decision module never stops an interaction.
``decision.end_talk`` is not called here.

**Operator.** With an :class:`~framework.runtime.operator.OperatorHooks` (``operator``, e.g. the
web console of ``hri run --console``), the planner waits at every step boundary while the
operator has paused the run (before the queued handlers run, so those queued meanwhile run
first); after ``DecisionMade`` it hands the proposal to the operator, publishes the verdict as
``OperatorDecision`` and executes the action the operator settled on (the feedback one round
later scores that action); and while the talk runs it carries out the operator's
interventions: ``say`` and ``action`` like a parallel handler's steps (parameters checked
against the action's schema, a failure logged), ``stop`` like :meth:`Planner.stop`.

**Handlers.** Every handler is subscribed for the whole run. The planner's single event pump
(one bus subscription to ``#``, processed in publication order) checks the handler's ``when``
condition at the moment the event is processed. Then:

* ``mode: interrupt`` (default): the handler is queued. The main flow runs queued handlers at
  its next *step boundary* - just before the next step starts at any nesting level (inside
  loops, ifs, sub-activities), and once more after the last step. A running step is never
  cut short: an ``ask`` in progress finishes its round first, so the user's question is
  counted in that round and answered right after it. Then the main flow resumes with the next
  step.
* ``mode: parallel``: the handler's steps start at once in a task of their own, alongside the
  main flow (no ``ask``/``decide`` there). A failure is logged and does not stop the run.

A handler that is queued or running is not triggered again (events arriving meanwhile are
ignored for it); ``once: true`` fires at most once per talk. Interrupting handlers run one
after the other, in the order they were triggered. A handler whose steps publish an event it
listens to once it has finished (directly, or through another handler) would loop for ever:
one triggered more than :data:`MAX_TRIGGERS_PER_S` times within one second of clock time ends
the talk as ``failed`` with one line naming it.

**Errors.** A failing step (unknown action, a template or condition that cannot be evaluated,
an action that raises, an action that does not finish within its timeout: ``Action.timeout``,
or a ``do`` step's ``timeout:``) ends the talk with ``status="failed"`` and ``error`` naming the
step's ``file:line:col``. :meth:`Planner.stop` ends it with ``status="cancelled"``.
"""

from __future__ import annotations

import asyncio
import contextvars
import json
import logging
import time
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import jsonschema

from framework.core.bus import EventBus, Subscription
from framework.core.clock import Clock
from framework.core.errors import HriError
from framework.core.events import (
    ActivityFinished,
    ActivityStarted,
    DecisionMade,
    ErrorEvent,
    Event,
    FeedbackScored,
    LogMessage,
    Message,
    RoundEnded,
    RoundStarted,
    SilenceDetected,
    SpeechEnded,
    StepStarted,
)
from framework.decision.baselines import FixedPolicyDecision
from framework.decision.episode import DecisionRecord, Episode, Judge
from framework.decision.module import Decision, DecisionModule
from framework.dsl.conditions import Expression, ExpressionError
from framework.dsl.decisions import decisions_per_talk
from framework.dsl.script import (
    BUILTIN_VARIABLES,
    ActivityScript,
    AskStep,
    DecideStep,
    DoStep,
    Handler,
    IfStep,
    IncludeStep,
    LogStep,
    LoopStep,
    RunStep,
    SayStep,
    SetStep,
    Step,
    WaitForStep,
    WaitStep,
    dsl_event_types,
)
from framework.dsl.templates import Template
from framework.interaction.action import ActionContext, ActionTimeout, get_action
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.observation import RoundObservation, observe_round
from framework.interaction.reward import PAPER_REWARD, RewardFunction
from framework.interaction.robot import RobotBackend
from framework.runtime.operator import Intervention, OperatorHooks, OperatorVerdict, Proposal
from framework.runtime.world_state import WorldState

log = logging.getLogger("adaptive_hri.planner")

#: A handler triggered more often than this within one second of clock time is a runaway loop.
MAX_TRIGGERS_PER_S = 1000
#: "main" while the main flow runs, "handler" inside handler steps (no nested interrupts).
_FLOW: contextvars.ContextVar[str] = contextvars.ContextVar("hri_planner_flow", default="main")


class ScriptRuntimeError(HriError):
    """A step failed while the script ran; the message starts with the step's file:line:col."""


class _StepError(HriError):
    """A step failed; the planner prefixes the step's location and re-raises ScriptRuntimeError."""


@dataclass
class RoundRecord:
    """One round: the robot asked ``prompt``, the user answered until silence (or timeout)."""

    round: int
    prompt: str
    start: float
    end: float
    observation: RoundObservation
    timed_out: bool = False
    #: What speech recognition heard (the texts of the round's ``SpeechEnded`` events).
    answer: str = ""


@dataclass
class TalkResult:
    """The outcome of one run of a script (one talk)."""

    status: str  # completed | failed | cancelled
    rounds: list[RoundRecord] = field(default_factory=list)
    decisions: list[DecisionRecord] = field(default_factory=list)
    #: Decisions the module made (``DecisionMade`` published, what the transcript counts),
    #: including one the talk ended before it was carried out (e.g. waiting for the operator).
    decisions_made: int = 0
    duration: float = 0.0
    error: str | None = None
    variables: dict[str, Any] = field(default_factory=dict)


class _Scope:
    """Local, read-only names (loop variables, activity parameters, ``event``)."""

    __slots__ = ("names", "parent")

    def __init__(self, names: dict[str, Any] | None = None, parent: _Scope | None = None) -> None:
        self.names = names or {}
        self.parent = parent


class _Env(Mapping[str, Any]):
    """What expressions see: locals, then script variables, then built-ins."""

    def __init__(self, planner: Planner, scope: _Scope) -> None:
        self.planner = planner
        self.scope = scope

    def __getitem__(self, key: str) -> Any:
        s: _Scope | None = self.scope
        while s is not None:
            if key in s.names:
                return s.names[key]
            s = s.parent
        if key in self.planner.variables:
            return self.planner.variables[key]
        if key in BUILTIN_VARIABLES:
            return self.planner._builtin(key)
        raise KeyError(key)

    def __contains__(self, key: object) -> bool:
        try:
            self[key]  # type: ignore[index]
        except KeyError:
            return False
        return True

    def __iter__(self) -> Iterator[str]:
        names: set[str] = set(self.planner.variables) | set(BUILTIN_VARIABLES)
        s: _Scope | None = self.scope
        while s is not None:
            names |= set(s.names)
            s = s.parent
        return iter(sorted(names))

    def __len__(self) -> int:
        return sum(1 for _ in self)


class _Recorder:
    """Collects one round's perception events (times relative to the round's start)."""

    def __init__(self) -> None:
        self.start: float | None = None
        self.events: list[tuple[float, Event]] = []
        self.done: asyncio.Future[float] = asyncio.get_running_loop().create_future()

    def feed(self, msg: Message) -> None:
        if (
            self.start is None
            or self.done.done()
            or msg.time < self.start
            or not msg.topic.startswith("perception/")
        ):
            return
        self.events.append((msg.time - self.start, msg.event))
        if isinstance(msg.event, SilenceDetected):
            self.done.set_result(msg.time)


@dataclass
class _Waiter:
    events: frozenset[str]
    where: Expression | None
    scope: _Scope
    start: float
    future: asyncio.Future[dict[str, Any]]


class _Stopped(Exception):
    pass


class Planner:
    """Runs one talk of a script; see the module docs for the exact semantics."""

    def __init__(
        self,
        script: ActivityScript,
        *,
        bus: EventBus,
        clock: Clock,
        robot: RobotBackend,
        decision: DecisionModule | None = None,
        talk: int = 0,
        variables: Mapping[str, Any] | None = None,
        reward: RewardFunction = PAPER_REWARD,
        person: str = "",
        judge: Judge | None = None,
        world: WorldState | None = None,
        operator: OperatorHooks | None = None,
    ) -> None:
        self.script = script
        self.operator = operator
        self.bus = bus
        self.clock = clock
        self.robot = robot
        self.decision = decision if decision is not None else FixedPolicyDecision()
        self.talk = talk
        self.reward = reward
        self.person = person
        self.variables: dict[str, Any] = json.loads(json.dumps(script.variables, default=str))
        self.variables.update(dict(variables or {}))
        self.episode = Episode(
            talk=talk,
            person=person,
            reward=reward,
            judge=judge,
            decisions_per_talk=decisions_per_talk(script, self.variables),
        )
        self.rounds: list[RoundRecord] = []
        self._last_decision = ""
        self._decisions_made = 0
        self._recorder: _Recorder | None = None
        self._waiters: list[_Waiter] = []
        self._interrupts: deque[tuple[Handler, dict[str, Any]]] = deque()
        self._busy: set[str] = set()
        self._fired: set[str] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self._trigger_times: dict[str, deque[float]] = {}
        self._failure: str | None = None  # a runaway handler: the talk fails with this error
        self.world = world if world is not None else WorldState()
        self._names = {cls: name for name, cls in dsl_event_types().items()}
        self._by_event: dict[str, list[Handler]] = {}
        for h in script.handlers:
            for e in h.events:
                self._by_event.setdefault(e, []).append(h)
        self._task: asyncio.Task[Any] | None = None
        self._stopping = False
        self._sub: Subscription | None = None
        self.result: TalkResult | None = None

    # ------------------------------------------------------------------ running
    async def run(self) -> TalkResult:
        """Run the script once; returns when it completed, failed or was stopped."""
        self._task = asyncio.current_task()
        t0 = self.clock.now()
        await self.bus.publish(ActivityStarted(name=self.script.name, file=self.script.file, talk=self.talk))
        self._sub = self.bus.subscribe("#", name=f"planner:{self.script.name}:{self.talk}", maxsize=100_000)
        self.world.take_over()  # what was perceived before this talk, then this pump feeds it
        pump = asyncio.get_running_loop().create_task(self._pump(self._sub), name="planner-pump")
        if self.operator is not None:
            self._spawn(self._interventions(), "planner-operator")
        status, error = "completed", None
        external_cancel = False
        try:
            await self._steps(self.script.steps, _Scope())
            await self._boundary()
        except asyncio.CancelledError:
            status = "cancelled"
            task = asyncio.current_task()
            if self._stopping and task is not None:
                task.uncancel()
                if self._failure is not None:
                    status, error = "failed", self._failure
            else:
                external_cancel = True
        except ScriptRuntimeError as exc:
            status, error = "failed", str(exc)
        except HriError as exc:
            status, error = "failed", str(exc)
        except Exception as exc:  # noqa: BLE001 - a robot/action bug must end the talk cleanly
            log.exception("script %s failed", self.script.name)
            status, error = "failed", f"{type(exc).__name__}: {exc}"
        finally:
            for t in list(self._tasks):
                t.cancel()
            while (left := self._sub.get_nowait()) is not None:  # not pumped yet: keep the state true
                if left.topic.startswith("perception/"):
                    self.world.feed(left)
            self._sub.close()
            self.world.hand_back()
            pump.cancel()
            await asyncio.gather(pump, *self._tasks, return_exceptions=True)
            result = TalkResult(
                status=status,
                rounds=list(self.rounds),
                decisions=list(self.episode.decisions),
                decisions_made=self._decisions_made,
                duration=self.clock.now() - t0,
                error=error,
                variables=dict(self.variables),
            )
            self.result = result
            if error:
                self.bus.publish_nowait(LogMessage(level="error", message=error))
            self.bus.publish_nowait(ActivityFinished(name=self.script.name, talk=self.talk, status=status))
        if external_cancel:
            raise asyncio.CancelledError()
        return result

    def stop(self) -> None:
        """End the run at once (status ``cancelled``); safe to call from any task."""
        if self._task is not None and not self._task.done():
            self._stopping = True
            self._task.cancel()

    # ------------------------------------------------------------------ the event pump
    async def _pump(self, sub: Subscription) -> None:
        async for msg in sub:
            try:
                self._on_message(msg)
            except Exception as exc:  # noqa: BLE001 - the pump must survive a bad event
                log.exception("planner failed on %s", msg.topic)
                self.bus.publish_nowait(
                    ErrorEvent(
                        source="planner", message=f"{type(exc).__name__}: {exc}", topic_of_event=msg.topic
                    )
                )

    def _on_message(self, msg: Message) -> None:
        ev = msg.event
        if msg.topic.startswith("perception/"):
            self.world.feed(msg)
        if self._recorder is not None:
            self._recorder.feed(msg)
        name = self._names.get(type(ev))
        if name is None:
            return
        evd: dict[str, Any] | None = None
        for w in list(self._waiters):
            if name in w.events and msg.time >= w.start and not w.future.done():
                evd = evd or _event_dict(name, msg)
                try:
                    ok = w.where is None or w.where.test(_Env(self, _Scope({"event": evd}, w.scope)))
                except ExpressionError as exc:
                    w.future.set_exception(_StepError(f"wait_for 'where': {exc}"))
                    continue
                if ok:
                    w.future.set_result(evd)
        for h in self._by_event.get(name, ()):
            self._trigger(h, evd or _event_dict(name, msg))

    def _trigger(self, h: Handler, evd: dict[str, Any]) -> None:
        if h.name in self._busy or (h.once and h.name in self._fired) or self._failure is not None:
            return
        if self._runaway(h):
            return
        if h.when is not None:
            try:
                if not h.when.test(_Env(self, _Scope({"event": evd}))):
                    return
            except ExpressionError as exc:
                self.bus.publish_nowait(
                    LogMessage(level="error", message=f"{h.loc}: handler '{h.name}' condition: {exc}")
                )
                return
        self._fired.add(h.name)
        self._busy.add(h.name)
        if h.mode == "parallel":
            task = asyncio.get_running_loop().create_task(self._parallel(h, evd), name=f"handler:{h.name}")
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
        else:
            self._interrupts.append((h, evd))

    def _spawn(self, coro: Any, name: str) -> None:
        """Run ``coro`` alongside the main flow until the talk ends."""
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _runaway(self, h: Handler) -> bool:
        """Whether ``h`` fired more than :data:`MAX_TRIGGERS_PER_S` times within one second of
        clock time: a handler whose steps publish an event it listens to (directly or through
        another handler) would otherwise run forever, in zero virtual time. The talk then fails
        with one line naming the handler."""
        now = self.clock.now()
        times = self._trigger_times.setdefault(h.name, deque())
        times.append(now)
        while times and times[0] <= now - 1.0:
            times.popleft()
        if len(times) <= MAX_TRIGGERS_PER_S:
            return False
        self._failure = (
            f"{h.loc}: handler '{h.name}' was triggered more than {MAX_TRIGGERS_PER_S} times "
            "within one second of clock time: it triggers itself (its steps publish an event "
            "it listens to, directly or through another handler); stopped"
        )
        if self._task is not None and not self._task.done():
            self._stopping = True
            self._task.cancel()
        return True

    async def _parallel(self, h: Handler, evd: dict[str, Any]) -> None:
        _FLOW.set("handler")
        try:
            await self._steps(h.steps, _Scope({"event": evd}))
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # noqa: BLE001 - a parallel handler must not stop the run
            log.warning("parallel handler %s failed: %s", h.name, exc)
            await self.bus.publish(LogMessage(level="error", message=f"handler '{h.name}' failed: {exc}"))
        finally:
            self._busy.discard(h.name)

    async def _boundary(self) -> None:
        """Run queued interrupting handlers (main flow only)."""
        if _FLOW.get() != "main":
            return
        while self._interrupts:
            h, evd = self._interrupts.popleft()
            token = _FLOW.set("handler")
            try:
                await self._steps(h.steps, _Scope({"event": evd}))
            finally:
                _FLOW.reset(token)
                self._busy.discard(h.name)

    # ------------------------------------------------------------------ steps
    async def _steps(self, steps: list[Step], scope: _Scope) -> None:
        for step in steps:
            if self.operator is not None:
                await self.operator.checkpoint()  # paused by the operator: wait here
            await self._boundary()
            await self._step(step, scope)

    async def _step(self, step: Step, scope: _Scope) -> None:
        await self.bus.publish(
            StepStarted(kind=step.kind, line=step.loc.line, detail=step.label or step.summary())
        )
        try:
            await _STEPS[type(step)](self, step, scope)
        except (ScriptRuntimeError, asyncio.CancelledError):
            raise
        except ExpressionError as exc:
            raise ScriptRuntimeError(f"{step.loc}: {step.kind} step: {exc}") from None
        except HriError as exc:
            raise ScriptRuntimeError(f"{step.loc}: {step.kind} step: {exc}") from None
        except Exception as exc:
            # one line for the user; the traceback only when logging asks for it (hri -v / --debug)
            log.info("%s step at %s failed", step.kind, step.loc, exc_info=True)
            who = f"action '{step.action}' raised " if isinstance(step, DoStep) else ""
            raise ScriptRuntimeError(
                f"{step.loc}: {step.kind} step failed: {who}{type(exc).__name__}: {exc}"
            ) from None

    def _env(self, scope: _Scope) -> _Env:
        return _Env(self, scope)

    def _value(self, v: Any, scope: _Scope) -> Any:
        if isinstance(v, Template):
            return v.value(self._env(scope))
        if isinstance(v, Expression):
            return v.evaluate(self._env(scope))
        if isinstance(v, dict):
            return {k: self._value(x, scope) for k, x in v.items()}
        if isinstance(v, list):
            return [self._value(x, scope) for x in v]
        return v

    async def _action(
        self, name: str, params: dict[str, Any], *, check: bool = False, timeout: float | None = None
    ) -> Any:
        action = get_action(name)
        if check:
            _check_params(name, type(action).parameters, params)
        ctx = ActionContext(robot=self.robot, bus=self.bus, clock=self.clock, variables=self.variables)
        limit = timeout if timeout is not None else action.timeout_for(params)
        if limit is None:
            return await action.execute(ctx, params)
        try:
            async with self.clock.timeout(limit):
                return await action.execute(ctx, params)
        except TimeoutError:
            raise ActionTimeout(
                f"action '{name}' did not finish within {limit:g} s of clock time "
                "(its timeout; a do step may set another with 'timeout:')"
            ) from None

    async def _s_say(self, step: SayStep, scope: _Scope) -> None:
        await self._action("say", {"text": step.text.render(self._env(scope))})

    async def _s_log(self, step: LogStep, scope: _Scope) -> None:
        await self.bus.publish(LogMessage(level=step.level, message=step.message.render(self._env(scope))))

    async def _s_wait(self, step: WaitStep, scope: _Scope) -> None:
        seconds = self._value(step.seconds, scope)
        await self._action("wait", {"seconds": seconds}, check=isinstance(step.seconds, Template))

    async def _s_do(self, step: DoStep, scope: _Scope) -> None:
        await self._action(step.action, self._value(step.params, scope), check=True, timeout=step.timeout)

    async def _s_set(self, step: SetStep, scope: _Scope) -> None:
        for k, v in step.assignments.items():
            self.variables[k] = self._value(v, scope)

    async def _s_if(self, step: IfStep, scope: _Scope) -> None:
        assert step.condition is not None
        branch = step.then if step.condition.test(self._env(scope)) else step.otherwise
        await self._steps(branch, scope)

    async def _s_loop(self, step: LoopStep, scope: _Scope) -> None:
        if step.while_ is not None:
            i = 0
            while step.while_.test(self._env(scope)):
                if i >= step.max_iterations:
                    await self.bus.publish(
                        LogMessage(
                            level="warning",
                            message=(
                                f"{step.loc}: while loop stopped after max_iterations={step.max_iterations}"
                            ),
                        )
                    )
                    return
                meta = {"index": i + 1, "index0": i, "length": None, "first": i == 0, "last": False}
                await self._steps(step.steps, _Scope({"loop": meta}, scope))
                i += 1
            return
        items: list[Any]
        if step.times is not None:
            n = step.times if isinstance(step.times, int) else step.times.evaluate(self._env(scope))
            if isinstance(n, bool) or not isinstance(n, int | float) or n < 0:
                raise ScriptRuntimeError(f"{step.loc}: repeat count must be a non-negative number, got {n!r}")
            items = list(range(1, int(n) + 1))
        else:
            value = self._value(step.over, scope)
            if isinstance(value, dict):
                value = list(value)
            if not isinstance(value, list):
                raise ScriptRuntimeError(
                    f"{step.loc}: loop needs a list, got {type(value).__name__} {value!r}"
                )
            items = value
        n_items = len(items)
        for i, item in enumerate(items):
            meta = {"index": i + 1, "index0": i, "length": n_items, "first": i == 0, "last": i == n_items - 1}
            await self._steps(step.steps, _Scope({step.var: item, "loop": meta}, scope))

    async def _s_run(self, step: RunStep, scope: _Scope) -> None:
        act = self.script.activities.get(step.activity)
        if act is None:
            raise ScriptRuntimeError(f"{step.loc}: unknown sub-activity '{step.activity}'")
        args = {**act.params, **self._value(step.args, scope)}
        await self._steps(act.steps, _Scope(args))  # lexical scope: script variables + parameters

    async def _s_include(self, step: IncludeStep, scope: _Scope) -> None:
        if step.script is None:
            raise ScriptRuntimeError(f"{step.loc}: include '{step.target}' was not loaded")
        await self._steps(step.script.steps, _Scope())

    async def _s_wait_for(self, step: WaitForStep, scope: _Scope) -> None:
        holding = self._holding(step, scope)
        if holding is not None:  # the state waited for already holds (e.g. the face is present)
            if step.store:
                self.variables[step.store] = holding
            return
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        w = _Waiter(frozenset(step.events), step.where, scope, self.clock.now(), fut)
        self._waiters.append(w)
        try:
            async with self.clock.timeout(step.timeout):
                evd: dict[str, Any] | None = await fut
        except TimeoutError:
            evd = None
        finally:
            self._waiters.remove(w)
        if step.store:
            self.variables[step.store] = evd
        if evd is None:
            await self._steps(step.on_timeout, scope)

    def _holding(self, step: WaitForStep, scope: _Scope) -> dict[str, Any] | None:
        """The event that made a waited-for *state* true, if it holds now and passes ``where``."""
        for name in step.events:
            msg = self.world.holding(name)
            if msg is None:
                continue
            evd = _event_dict(name, msg)
            try:
                if step.where is None or step.where.test(_Env(self, _Scope({"event": evd}, scope))):
                    return evd
            except ExpressionError as exc:
                raise _StepError(f"wait_for 'where': {exc}") from None
        return None

    async def _s_ask(self, step: AskStep, scope: _Scope) -> None:
        text = step.text.render(self._env(scope))
        rnd = self.episode.rounds
        rec = _Recorder()
        self._recorder = rec
        try:
            await self._action("ask", {"text": text})
            rec.start = start = self.clock.now()
            await self.bus.publish(RoundStarted(talk=self.talk, round=rnd))
            timed_out = False
            try:
                async with self.clock.timeout(step.timeout):
                    end = await rec.done
            except TimeoutError:
                timed_out, end = True, self.clock.now()
        finally:
            self._recorder = None
        obs = observe_round(list(rec.events), end - start)
        heard = " ".join(ev.text for _, ev in rec.events if isinstance(ev, SpeechEnded) and ev.text)
        self.rounds.append(
            RoundRecord(
                round=rnd,
                prompt=text,
                start=start,
                end=end,
                observation=obs,
                timed_out=timed_out,
                answer=heard,
            )
        )
        scored = self.episode.observed(obs)
        await self.bus.publish(
            RoundEnded(talk=self.talk, round=rnd, observation=obs.to_dict(), timed_out=timed_out)
        )
        await self._feedback(scored)
        if timed_out:
            await self._steps(step.on_timeout, scope)

    async def _feedback(self, scored: list[DecisionRecord]) -> None:
        """Publish and hand on the feedback of the decisions the last round scored."""
        for rec in scored:
            fb = rec.feedback
            assert fb is not None
            await self.bus.publish(
                FeedbackScored(
                    talk=self.talk, round=rec.round, action=fb.action, reward=fb.reward, label=fb.label
                )
            )
            try:
                await self.decision.feedback(fb)
            except Exception as exc:  # noqa: BLE001 - learning must not stop the interaction
                log.warning("decision module feedback failed: %s", exc)
                await self.bus.publish(LogMessage(level="error", message=f"decision feedback failed: {exc}"))

    async def _s_decide(self, step: DecideStep, scope: _Scope) -> None:
        ctx = self.episode.context(self.robot.state, step.candidates or ADAPTIVE_ACTIONS, self.variables)
        t, wall = self.clock.now(), time.perf_counter()
        try:
            decision = await self.decision.decide(ctx)
            if not isinstance(decision, Decision) or decision.action not in ctx.candidates:
                got = decision.action if isinstance(decision, Decision) else decision
                raise ValueError(f"chose {got!r}, which is not a candidate")
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # noqa: BLE001 - fall back, never stop the interaction
            fallback = "nothing" if "nothing" in ctx.candidates else ctx.candidates[0]
            reason = f"decision module failed ({type(exc).__name__}: {exc}); fallback {fallback}"
            log.warning("%s", reason)
            await self.bus.publish(LogMessage(level="error", message=f"{step.loc}: {reason}"))
            decision = Decision(action=fallback, reason=reason)
        elapsed_ms = (self.clock.now() - t) * 1000.0
        compute_ms = (time.perf_counter() - wall) * 1000.0
        module = getattr(self.decision, "name", "") or type(self.decision).__name__
        await self.bus.publish(
            DecisionMade(
                talk=self.talk,
                round=ctx.round,
                module=module,
                action=decision.action,
                scores=dict(decision.scores),
                predicted=dict(decision.predicted),
                reason=decision.reason,
                elapsed_ms=elapsed_ms,
                candidates=list(ctx.candidates),
                compute_ms=round(compute_ms, 3),
            )
        )
        self._decisions_made += 1
        if self.operator is not None:
            decision = await self._review(ctx.round, tuple(ctx.candidates), decision, module)
        await self._action(decision.action, {})
        self.episode.decided(ctx, decision)
        self._last_decision = decision.action
        if step.store:
            self.variables[step.store] = decision.action

    # ------------------------------------------------------------------ the operator
    async def _review(
        self, rnd: int, candidates: tuple[str, ...], decision: Decision, module: str
    ) -> Decision:
        """The operator settles the module's proposal (published as ``OperatorDecision``)."""
        assert self.operator is not None
        proposal = Proposal(
            talk=self.talk,
            round=rnd,
            candidates=candidates,
            chosen=decision.action,
            scores=dict(decision.scores),
            predicted=dict(decision.predicted),
            module=module,
            reason=decision.reason,
        )
        verdict = await self.operator.review(proposal)
        if verdict.action not in candidates:  # not a choice the operator had: the proposal stands
            log.warning("operator chose %r, which is not a candidate", verdict.action)
            verdict = OperatorVerdict.auto(proposal, verdict.autonomy)
        await self.bus.publish(verdict.to_event())
        if not verdict.overridden:
            return decision
        who = verdict.operator or "the operator"
        return Decision(
            action=verdict.action,
            scores=decision.scores,
            predicted=decision.predicted,
            reason=f"{verdict.verdict} by {who} (module: {decision.action})",
        )

    async def _interventions(self) -> None:
        """Carry out the operator's interventions while the talk runs."""
        assert self.operator is not None
        while True:
            iv = await self.operator.intervention()
            if iv.command == "stop":
                self.stop()
                return
            self._spawn(self._intervene(iv), f"operator:{iv.command}")

    async def _intervene(self, iv: Intervention) -> None:
        name, params = ("say", {"text": iv.text}) if iv.command == "say" else (iv.action, dict(iv.params))
        try:
            await self._action(name, params, check=True)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # noqa: BLE001 - an operator's action must not stop the talk
            log.warning("operator action %s failed: %s", name, exc)
            await self.bus.publish(
                LogMessage(
                    level="error", message=f"operator {iv.command} '{name}' ({iv.operator}) failed: {exc}"
                )
            )

    # ------------------------------------------------------------------ built-in variables
    def _builtin(self, name: str) -> Any:
        if name == "round":
            return self.episode.rounds
        if name == "talk":
            return self.talk
        if name == "person":
            return self.person
        if name == "robot":
            return self.robot.state.to_dict()
        if name == "decision":
            return self._last_decision
        if name == "perception":
            return self._perception()
        if name == "last_round":
            if not self.rounds:
                return {
                    "round": -1,
                    "prompt": "",
                    "answer": "",
                    "timed_out": False,
                    "duration": 0.0,
                    "observation": RoundObservation().to_dict(),
                }
            r = self.rounds[-1]
            return {
                "round": r.round,
                "prompt": r.prompt,
                "answer": r.answer,
                "timed_out": r.timed_out,
                "duration": r.end - r.start,
                "observation": r.observation.to_dict(),
            }
        raise KeyError(name)  # pragma: no cover - BUILTIN_VARIABLES and this list agree

    def _perception(self) -> dict[str, Any]:
        rec = self._recorder
        if rec is not None and rec.start is not None:
            obs = observe_round(list(rec.events), max(1e-9, self.clock.now() - rec.start))
        else:
            obs = self.episode.observation or RoundObservation()
        d = obs.to_dict()
        return {
            "emotion": d["emotions"],
            "gaze": d["gaze"],
            "questions": obs.number_of_question_asked,
            "user_speech_time": obs.user_speech_time,
            "silence_detected": obs.silence_detected,
            "face_lost": d["triggered"]["face_lost"],
            "time_from_last_event": obs.time_from_last_event,
            "time_from_last_question": obs.time_from_last_question,
            **self.world.as_variables(),
        }


def _event_dict(name: str, msg: Message) -> dict[str, Any]:
    return {**msg.event.to_dict(), "type": name, "topic": msg.topic, "time": msg.time}


_VALIDATORS: dict[str, Any] = {}


def _check_params(name: str, schema: dict[str, Any], params: dict[str, Any]) -> None:
    """Validate rendered parameters at run time (templated values are known only now)."""
    key = name + json.dumps(schema, sort_keys=True, default=str)
    v = _VALIDATORS.get(key)
    if v is None:
        v = _VALIDATORS[key] = jsonschema.validators.validator_for(schema)(schema)
    err = jsonschema.exceptions.best_match(v.iter_errors(params))
    if err is not None:
        where = ".".join(str(x) for x in err.absolute_path)
        raise _StepError(
            f"action '{name}': {'parameter ' + repr(where) + ': ' if where else ''}{err.message}"
        )


_STEPS: dict[type[Step], Any] = {
    SayStep: Planner._s_say,
    AskStep: Planner._s_ask,
    WaitStep: Planner._s_wait,
    WaitForStep: Planner._s_wait_for,
    DecideStep: Planner._s_decide,
    DoStep: Planner._s_do,
    SetStep: Planner._s_set,
    IfStep: Planner._s_if,
    LoopStep: Planner._s_loop,
    RunStep: Planner._s_run,
    IncludeStep: Planner._s_include,
    LogStep: Planner._s_log,
}
