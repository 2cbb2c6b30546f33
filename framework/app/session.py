"""A session: one activity script run for N talks with one person (what ``hri run`` does).

:func:`run_session` builds everything a run needs and tears it down again, also on Ctrl-C:

* the **clock** - :class:`~framework.core.clock.VirtualClock` by default (a 12-question interview
  takes milliseconds), :class:`~framework.core.clock.WallClock` with ``realtime`` (``speed`` > 1
  runs faster than real time). A run with a ``broker`` or on a robot always uses the wall clock,
  because remote peers and robots live in real time;
* the **bus** and its **transport** - in-process, or MQTT when ``broker`` is set;
* the **robot** and the person in front of it (:mod:`framework.app.robots`) - by default a
  :class:`~simulator.live.pepper.SimulatedPepper` with the simulated user
  ``simulator.user.persona_user.create_user(persona, individual, seed)`` in front of it, whose
  expert system labels the decisions; with a robot URL (``robot``) the backend for its scheme
  (NAOqi: ``naoqi://``, ``naoqi+tcp://``), its perception from the robot, no judge, and always
  the wall clock. If the robot is lost mid-run (its connection dropped) the talk ends as
  ``cancelled``, a ``LogMessage`` at level ``error`` says in which talk and round, and
  :attr:`SessionResult.error` holds that one line; a robot that cannot take a talk's start state
  (a call hangs or fails) stops the run alike (an ``ErrorEvent``, the line, the talk ``failed``);
* the **decision module** - ``DECISION_MODULES.build(name, decision_options, provided=...)``
  (:func:`make_decision_module`), the run providing ``seed``, ``bus``, ``clock``, ``person``,
  the default model, ``reporter`` and ``reward`` to the modules that declare them; it is built
  before anything runs, so a bad option fails first;
* the **subscribers** - the live transcript (unless ``transcript=False``) and the JSON Lines
  event log (``log``);
* the **operator console** (``operator_console``, ``hri run --console``): a web page showing
  the run and letting one operator pause it, settle decisions and intervene
  (:mod:`framework.runtime.console`); each talk's planner gets it as its operator. On the
  virtual clock it is watch-only (its waits would run in simulated time); ``hri run --console``
  therefore runs on the wall clock.

Each talk draws the robot's gaze strategy from human / stare / random with a seeded RNG (the
paper's Algorithm 2) unless ``gaze_strategy`` fixes it or the script's main flow sets one with a
literal ``gaze_strategy`` step (a later ``gaze_strategy`` step still changes it while the talk
runs), resets the robot's expressive state, runs the script's
planner, and then calls ``decision.end_talk(talk)``, where learning modules adapt. Ctrl-C (or
SIGTERM) stops the robot at once (:meth:`~framework.interaction.robot.RobotBackend.stop`: on
Pepper its speech), then ends the talk as ``cancelled``.

Same seed, same script, virtual clock -> byte-identical event logs.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import random
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.app.bootstrap import ensure_default_model
from framework.app.robots import SIMULATED, Cast, make_cast
from framework.core.bus import EventBus
from framework.core.clock import Clock, VirtualClock, WallClock
from framework.core.errors import ConfigError, HriError
from framework.core.events import GAZE_STRATEGIES, ActivityFinished, ErrorEvent, LogMessage
from framework.core.registry import load_module
from framework.core.reporter import SILENT, Reporter
from framework.core.signals import on_stop_signal
from framework.core.topics import segment_problem, unique_id
from framework.core.transport import InProcessTransport, Transport
from framework.decision.module import DECISION_MODULES, DecisionModule
from framework.decision.service import reply_topic
from framework.dsl.loader import load_script
from framework.dsl.script import ActivityScript, DoStep, walk_steps
from framework.interaction.reward import PAPER_REWARD, RewardFunction
from framework.interaction.robot import RobotBackend
from framework.runtime.console.config import ConsoleConfig, require_web_stack
from framework.runtime.event_log import EventLogWriter
from framework.runtime.planner import Planner, TalkResult
from framework.runtime.transcript import Transcript
from framework.runtime.world_state import WorldState

if TYPE_CHECKING:
    from rich.console import Console

    from framework.mqtt.broker_url import BrokerUrl
    from framework.runtime.console.server import ConsoleServer
    from simulator.live.participant import SimulatedParticipant

log = logging.getLogger("adaptive_hri.session")


@dataclass
class SessionConfig:
    """Everything that defines a run (the ``hri run`` options)."""

    script: Path
    seed: int = 0
    realtime: bool = False
    speed: float = 1.0
    decision: str = "mpc"
    decision_options: dict[str, Any] = field(default_factory=dict)
    talks: int = 1
    persona: str = "talkative"
    individual: int | None = None
    log: Path | None = None
    #: Record wall-clock compute times in the log (then same-seed logs differ in those fields).
    log_timings: bool = False
    transcript: bool = True
    #: Candidates (and emotion/gaze shares) shown per decision/round in the transcript; 0 = all.
    transcript_top: int = 3
    #: A broker URL (text, or a parsed :class:`~framework.mqtt.broker_url.BrokerUrl` carrying a
    #: password from a file or the environment).
    broker: str | BrokerUrl | None = None
    actions_modules: list[str] = field(default_factory=list)
    variables: dict[str, Any] = field(default_factory=dict)
    #: Fix the robot's gaze strategy for every talk (None: drawn per talk from the seed).
    gaze_strategy: str | None = None
    #: The reward of Eq. 1 the run scores every decision with (``FeedbackScored.reward``, the
    #: transcript, what an adapting module learns from); decision modules that declare a
    #: ``reward`` option plan with it unless their own option says otherwise.
    reward: RewardFunction = PAPER_REWARD
    #: Where the transcript goes (a rich Console on stdout by default).
    console: Console | None = None
    #: Messages and progress of long work (building the default model, the talks of a quiet run).
    reporter: Reporter = SILENT
    #: Serve the operator console (None: no console).
    operator_console: ConsoleConfig | None = None
    #: The robot: ``sim`` (the simulated Pepper and the simulated user), or a robot URL
    #: (:mod:`framework.app.robots`); ``robot_password_file`` and ``robot_options`` go to its backend.
    robot: str = SIMULATED
    robot_password_file: Path | None = None
    robot_options: dict[str, Any] = field(default_factory=dict)


#: Talks whose full records (:class:`~framework.runtime.planner.TalkResult`: rounds with their
#: observations, decisions with their contexts and feedback, ~50-130 kB each) a session keeps:
#: the most recent ones. Every talk keeps its :class:`TalkOutcome` (a few hundred bytes), so a
#: study of thousands of talks runs in flat memory.
KEEP_TALKS = 10


@dataclass(frozen=True)
class TalkOutcome:
    """What a study needs of one talk, kept for every talk of a session."""

    status: str
    error: str | None
    rounds: int
    timed_out: int
    #: The reward of each scored decision, in order (decisions not scored yet are left out).
    rewards: tuple[float, ...]
    #: Decisions the module made (as the transcript's table counts them; a last one may not
    #: have been carried out when the talk was stopped while it waited for the operator).
    decisions: int
    duration: float

    @classmethod
    def of(cls, result: TalkResult) -> TalkOutcome:
        return cls(
            status=result.status,
            error=result.error,
            rounds=len(result.rounds),
            timed_out=sum(1 for r in result.rounds if r.timed_out),
            rewards=tuple(d.feedback.reward for d in result.decisions if d.feedback is not None),
            decisions=result.decisions_made,
            duration=result.duration,
        )


@dataclass
class SessionResult:
    """What a run produced: an outcome per talk, and the full records of the last
    :data:`KEEP_TALKS` talks."""

    talks: list[TalkResult]
    outcomes: list[TalkOutcome] = field(default_factory=list)
    interrupted: bool = False
    #: The stop signal that interrupted the run (``signal.SIGINT`` or ``SIGTERM``; 0 if none).
    interrupted_by: int = 0
    log: Path | None = None
    events_logged: int = 0
    wall_s: float = 0.0
    #: Part of ``wall_s`` spent setting the decision module up (building the default model).
    setup_s: float = 0.0
    clock_s: float = 0.0
    gaze_strategies: list[str] = field(default_factory=list)
    #: The operator who stopped the talk from the console ('' if nobody did).
    stopped_by: str = ""
    #: Why the run stopped early, in one line (the robot was lost, or failed at a talk start), else None.
    error: str | None = None

    @property
    def ok(self) -> bool:
        completed = all(t.status == "completed" for t in self.outcomes)
        return not self.interrupted and self.error is None and completed


def make_clock(realtime: bool, speed: float = 1.0) -> Clock:
    """The run's clock: virtual unless ``realtime``."""
    if speed <= 0:
        raise ConfigError(f"the speed must be positive (got {speed})")
    return WallClock(speed) if realtime else VirtualClock()


#: Topics a robot-side run receives from the broker, besides its own decision replies.
REMOTE_TOPICS: tuple[str, ...] = ("perception/camera/#",)


def remote_topics(client_id: str) -> tuple[str, ...]:
    """What the robot ``client_id`` receives: the decision service's replies to it, and a remote
    camera's perception (not other robots' replies: a broker ACL may deny reading them)."""
    return (reply_topic(client_id), *REMOTE_TOPICS)


def run_client_id(cfg: SessionConfig) -> str:
    """The run's id on the broker and at the decision service: the remote module's
    ``client_id`` option when given, else new and random (unique per run)."""
    given = cfg.decision_options.get("client_id")
    if given is not None:
        problem = segment_problem(given)
        if problem is not None:
            raise ConfigError(f"decision option 'client_id' {problem} (it is the MQTT client id)")
        return str(given)
    return unique_id("hri-run")


def make_transport(broker: str | BrokerUrl | None, client_id: str | None = None) -> Transport:
    """In-process, or MQTT to ``broker`` as ``client_id`` (imported lazily: only MQTT runs need
    aiomqtt)."""
    if broker is None:
        return InProcessTransport()
    try:
        from framework.mqtt.transport import MqttTransport  # optional: aiomqtt, only MQTT runs need it
    except ModuleNotFoundError as exc:
        if exc.name == "framework.mqtt.transport":
            raise ConfigError(
                "the MQTT transport (framework.mqtt.transport) is not available in this installation"
            ) from None
        raise
    # Only what this robot needs from other processes: replies of the decision service and a
    # remote camera's perception. Subscribing to everything the local bus listens to (the log
    # and transcript listen to '#') would mix in other robots' events on a shared broker.
    client_id = client_id or unique_id("hri-run")
    return MqttTransport(broker, client_id=client_id, remote_topics=remote_topics(client_id))


def decision_factory(name: str) -> Callable[..., DecisionModule]:
    """The registered factory of decision module ``name`` (a :class:`ConfigError` naming the
    available modules when ``name`` is unknown)."""
    return DECISION_MODULES.get(name)


_LOADED_PLUGINS: set[str] = set()


def load_action_modules(specs: list[str]) -> None:
    """Import each ``--actions`` module once per process (its actions register themselves; the
    built-ins come through the package's entry point)."""
    for spec in specs:
        key = str(Path(spec).resolve()) if spec.endswith(".py") or "/" in spec else spec
        if key in _LOADED_PLUGINS:
            continue
        load_module(spec)
        _LOADED_PLUGINS.add(key)


def default_model(reporter: Reporter = SILENT) -> Path:
    """The default user model file, generated and trained on first use (see
    :mod:`framework.app.bootstrap`); what a run gives decision modules that take a ``model``."""
    return ensure_default_model(reporter)


def make_decision_module(
    name: str,
    *,
    seed: int = 0,
    bus: EventBus | None = None,
    clock: Clock | None = None,
    person: str = "",
    options: dict[str, Any] | None = None,
    reporter: Reporter = SILENT,
    reward: RewardFunction = PAPER_REWARD,
) -> DecisionModule:
    """Build the registered decision module ``name`` with the user's ``options``.

    The run provides ``seed``, ``bus``, ``clock``, ``person``, the default user model (built
    on first use, see :mod:`framework.app.bootstrap`), its ``reporter`` (what the module tells
    the user, e.g. the MPC's background compile, is not part of the event log) and its
    ``reward`` (the one the run scores decisions with) to the modules that declare them.
    """
    model = functools.partial(default_model, reporter)
    provided: dict[str, Any] = {
        "seed": seed,
        "bus": bus,
        "clock": clock,
        "person": person,
        "model": model,
        "default_model": model,
        "reporter": reporter,
        "reward": reward,
    }
    module = DECISION_MODULES.build(name, options, provided=provided)
    if not isinstance(module, DecisionModule):
        raise ConfigError(
            f"decision module {name!r} did not build a DecisionModule (got {type(module).__name__})"
        )
    return module


def script_gaze_strategy(script: ActivityScript) -> str | None:
    """The gaze strategy the script's main flow sets with a literal ``gaze_strategy`` step, if any."""
    for step in walk_steps(list(script.steps)):
        if isinstance(step, DoStep) and step.action == "gaze_strategy":
            value = step.params.get("strategy")
            literal = value if isinstance(value, str) else getattr(value, "source", None)
            if getattr(value, "parts", (literal,)) == (literal,) and literal in GAZE_STRATEGIES:
                return str(literal)
            return None
    return None


class Session:
    """One run; :func:`run_session` is the synchronous entry point."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        self.interrupted = False
        self.interrupted_by = 0
        self.results: deque[TalkResult] = deque(maxlen=KEEP_TALKS)
        self.outcomes: list[TalkOutcome] = []
        self.gaze_strategies: list[str] = []
        self.writer: EventLogWriter | None = None
        self.transcript: Transcript | None = None
        self.clock: Clock | None = None
        self._talks_task: asyncio.Task[None] | None = None
        self._planner: Planner | None = None
        #: The talk whose start state the robot is taking (between talks otherwise None).
        self._talk_starting: int | None = None
        #: The event loop the run runs on (set by :meth:`run`; see :meth:`request_stop`).
        self._loop: asyncio.AbstractEventLoop | None = None
        self._robot_stop: asyncio.Task[None] | None = None
        self._bus: EventBus | None = None
        self.cast: Cast | None = None
        self.script: ActivityScript | None = None
        self.error: str | None = None
        #: Wall seconds the decision module's setup took (e.g. building the default model).
        self.setup_s = 0.0
        #: The operator console while the run serves it.
        self.operator_console: ConsoleServer | None = None
        self.stopped_by = ""

    def prepare(self) -> ActivityScript:
        """Load plugins and the script, once (raises ValidationError / ConfigError before anything
        runs)."""
        if self.script is not None:
            return self.script
        cfg = self.config
        if cfg.talks < 1:
            raise ConfigError(f"the number of talks must be at least 1 (got {cfg.talks})")
        if cfg.gaze_strategy is not None and cfg.gaze_strategy not in GAZE_STRATEGIES:
            raise ConfigError(
                f"gaze strategy {cfg.gaze_strategy!r} is not one of {', '.join(GAZE_STRATEGIES)}"
            )
        load_action_modules(cfg.actions_modules)
        script = load_script(cfg.script)
        for name in cfg.variables:
            problem = script.unknown_variable(name)
            if problem:
                raise ConfigError(problem)
        decision_factory(cfg.decision)
        # a bad persona, robot URL or robot option fails before the run
        self.cast = make_cast(
            cfg.robot,
            persona=cfg.persona,
            individual=cfg.individual,
            seed=cfg.seed,
            password_file=cfg.robot_password_file,
            options=cfg.robot_options,
        )
        if cfg.operator_console is not None:
            require_web_stack()
        self.script = script
        return script

    def run(self) -> SessionResult:
        script = self.prepare()
        cfg = self.config
        assert self.cast is not None, "prepare() builds the cast"
        self.clock = clock = make_clock(
            cfg.realtime or cfg.broker is not None or not self.cast.simulated, cfg.speed
        )
        t0 = time.perf_counter()
        try:
            clock.run(self._main(script, clock))
        except KeyboardInterrupt as exc:  # a second Ctrl-C, or one before the handler was installed
            self.interrupted = True
            self.interrupted_by = self.interrupted_by or int(getattr(exc, "signum", signal.SIGINT))
        finally:
            if self.writer is not None:
                self.writer.close()
        return SessionResult(
            talks=list(self.results),
            outcomes=list(self.outcomes),
            interrupted=self.interrupted,
            interrupted_by=self.interrupted_by if self.interrupted else 0,
            log=cfg.log,
            events_logged=self.writer.count if self.writer else 0,
            wall_s=time.perf_counter() - t0,
            setup_s=self.setup_s,
            clock_s=clock.now(),
            gaze_strategies=self.gaze_strategies,
            stopped_by=self.stopped_by,
            error=self.error,
        )

    def _keep(self, result: TalkResult) -> None:
        self.results.append(result)  # the last KEEP_TALKS in full
        self.outcomes.append(TalkOutcome.of(result))

    def request_stop(self) -> None:
        """Stop the run as Ctrl-C does: the robot stops speaking, the talk ends ``cancelled``
        with its rounds so far, the log is flushed and :meth:`run` returns ``interrupted``.
        Safe to call from any thread (e.g. a benchmark or a test driving the run)."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return  # not running (yet, or any more)
        try:
            here = asyncio.get_running_loop()
        except RuntimeError:
            here = None
        if here is loop:
            self._on_signal(0)
        else:
            loop.call_soon_threadsafe(self._on_signal, 0)

    def _on_signal(self, signum: int) -> None:
        self.interrupted = True  # the handlers are gone: a second Ctrl-C interrupts hard
        self.interrupted_by = signum
        if self.cast is not None:  # the robot stops speaking first; the run waits for it at the end
            loop = asyncio.get_running_loop()
            self._robot_stop = loop.create_task(self.cast.robot.stop(), name="robot-stop")
        self._stop_talks()

    def _stop_talks(self) -> None:
        planner = self._planner
        if planner is not None and planner.result is None:
            planner.stop()  # the talk ends as 'cancelled', with its rounds so far
        elif self._talks_task is not None:
            self._talks_task.cancel()

    def _on_robot_lost(self, error: Exception) -> None:
        """The robot is gone: end the run, and say in the log where it stopped."""
        if self.error is not None or (self._talks_task is not None and self._talks_task.done()):
            return  # reported already, or the talks are over (what they recorded is complete)
        planner = self._planner
        if planner is not None:
            done = planner.episode.rounds
            where = f"talk {planner.talk}, round {done} ({done} round(s) completed)"
        elif self._talk_starting is not None:
            where = f"at the start of talk {self._talk_starting}"
        else:
            where = f"after talk {len(self.outcomes) - 1}" if self.outcomes else "before the first talk"
        self.error = f"robot lost in {where}: {error}"
        if self._bus is not None:
            self._bus.publish_nowait(LogMessage(level="error", message=f"run stopped: {self.error}"))
        self._stop_talks()

    async def _main(self, script: ActivityScript, clock: Clock) -> None:
        cfg = self.config
        assert self.cast is not None, "prepare() builds the cast"
        cast = self.cast
        loop = self._loop = asyncio.get_running_loop()
        stop_signals = contextlib.ExitStack()
        origin = "local" if cfg.broker is None else run_client_id(cfg)
        transport = make_transport(cfg.broker, origin)
        bus = self._bus = EventBus(clock, transport, origin=origin)
        # built first (construction does no work): a bad decision option fails before anything
        # runs or is logged
        module = make_decision_module(
            cfg.decision,
            seed=cfg.seed,
            bus=bus,
            clock=clock,
            person=cast.person,
            options=cfg.decision_options,
            reporter=cfg.reporter,
            reward=cfg.reward,
        )
        if cfg.log is not None:
            self.writer = EventLogWriter(cfg.log, timings=cfg.log_timings)
            self.writer.attach(bus)
        if cfg.transcript:
            self.transcript = Transcript(cfg.console, top=cfg.transcript_top)
            self.transcript.attach(bus)
        robot: RobotBackend | None = None
        participant: SimulatedParticipant | None = None
        decision: DecisionModule | None = None
        world = WorldState()
        try:
            if cfg.operator_console is not None:
                await self._open_console(cfg.operator_console, bus, script, clock)
            await bus.start()
            world.attach(bus)  # what is perceived from now on, also before the first talk
            person = cast.person
            await cast.robot.setup(bus, clock)  # a robot that cannot be reached fails here, first
            robot = cast.robot
            robot.on_lost(self._on_robot_lost)
            decision = module  # set up (and shut down) from here on
            t_setup = time.perf_counter()
            await decision.setup()
            self.setup_s = time.perf_counter() - t_setup
            on = "" if cast.simulated else f", robot {cast.shown}"
            bus.publish_nowait(
                LogMessage(
                    message=f"session: {Path(cfg.script).name}, seed {cfg.seed}, "
                    f"decision {cfg.decision}, person {person}{on}, "
                    f"{cfg.talks} talk(s)"
                )
            )
            if cast.participant is not None:
                participant = cast.participant
                await participant.setup(bus, clock)  # the person sits down: their face is found
            # from here on Ctrl-C stops the talk cleanly; before (e.g. while a decision module
            # trains its model synchronously in setup) it raises KeyboardInterrupt at once
            stop_signals.enter_context(on_stop_signal(loop, self._on_signal))
            if self.error is not None or self.interrupted:  # the robot was lost / stop was requested
                return
            self._talks_task = loop.create_task(
                self._talks(script, bus, clock, robot, participant, decision, world)
            )
            try:
                await self._talks_task
            except asyncio.CancelledError:
                if not self.interrupted and self.error is None:
                    raise
            if self.interrupted:
                bus.publish_nowait(
                    LogMessage(level="warning", message="interrupted: run stopped by the user")
                )
        finally:
            stop_signals.close()
            if self._robot_stop is not None:
                with contextlib.suppress(Exception):
                    await asyncio.wait([self._robot_stop], timeout=5.0)
            if participant is not None:
                await participant.shutdown()
            if robot is not None:
                await robot.shutdown()
            if decision is not None:
                with contextlib.suppress(Exception):
                    await decision.shutdown()
            await bus.stop()
            if self.writer is not None:
                self.writer.close()
            if self.operator_console is not None:
                if any(t.status == "cancelled" for t in self.results) and not self.interrupted:
                    self.stopped_by = self.operator_console.stopped_by
                self.operator_console.end_of_stream(
                    f"{self.stopped_by} stopped the talk"
                    if self.stopped_by
                    else "the run was interrupted"
                    if self.interrupted
                    else "the run ended"
                )
                await self.operator_console.stop()  # the pages keep the final state

    async def _open_console(
        self, config: ConsoleConfig, bus: EventBus, script: ActivityScript, clock: Clock
    ) -> None:
        # optional: the console's web stack (uvicorn, starlette), only with the operator console
        from framework.runtime.console.server import console_banner, open_live_console

        self.operator_console = await open_live_console(
            replace(config, virtual_clock=clock.virtual), bus, script
        )
        self.config.reporter.message(console_banner(self.operator_console))

    async def _talks(
        self,
        script: ActivityScript,
        bus: EventBus,
        clock: Clock,
        robot: RobotBackend,
        participant: SimulatedParticipant | None,
        decision: DecisionModule,
        world: WorldState,
    ) -> None:
        cfg = self.config
        if self.operator_console is not None and self.operator_console.config.wait_for_viewer:
            await self.operator_console.wait_for_viewer()
        rng = random.Random(f"gaze-strategy:{cfg.seed}")
        fixed = cfg.gaze_strategy or script_gaze_strategy(script)
        # a progress bar over the talks for quiet multi-talk runs (the transcript shows them otherwise)
        reporter = cfg.reporter if not cfg.transcript and cfg.talks > 1 else SILENT
        with reporter.task("talks", total=cfg.talks) as progress:
            await self._run_talks(
                script, bus, clock, robot, participant, decision, world, rng, fixed, progress.advance
            )

    async def _run_talks(
        self,
        script: ActivityScript,
        bus: EventBus,
        clock: Clock,
        robot: RobotBackend,
        participant: SimulatedParticipant | None,
        decision: DecisionModule,
        world: WorldState,
        rng: random.Random,
        fixed: str | None,
        advance: Callable[[], None],
    ) -> None:
        cfg = self.config
        assert self.cast is not None
        for talk in range(cfg.talks):
            drawn = rng.choice(GAZE_STRATEGIES)  # drawn every talk, so a fixed one keeps the sequence
            strategy = fixed or drawn
            self.gaze_strategies.append(strategy)
            if participant is not None:
                await participant.start_talk(talk, strategy)
            if not await self._start_talk(bus, robot, script, talk, strategy):
                break
            planner = self._planner = Planner(
                script,
                bus=bus,
                clock=clock,
                robot=robot,
                decision=decision,
                talk=talk,
                variables=dict(cfg.variables),
                reward=cfg.reward,
                person=self.cast.person,
                judge=self.cast.judge,
                world=world,
                operator=self.operator_console,
            )
            try:
                result = await planner.run()
            except asyncio.CancelledError:
                if planner.result is not None:
                    self._keep(planner.result)
                raise
            finally:
                self._planner = None
            self._keep(result)
            if self.interrupted or self.error is not None or result.status != "completed":
                break
            await decision.end_talk(talk)
            advance()

    async def _start_talk(
        self, bus: EventBus, robot: RobotBackend, script: ActivityScript, talk: int, strategy: str
    ) -> bool:
        """The robot takes the talk's start state; if it cannot, the run stops as for a lost robot:
        an ``ErrorEvent``, ``run stopped: ...`` saying where, and the talk ``failed``."""
        self._talk_starting = talk
        try:
            await robot.start_talk(talk, strategy)
            return True
        except HriError as exc:
            message = str(exc)
        except Exception as exc:  # noqa: BLE001 - a robot bug must end the run cleanly, and logged
            log.exception("the robot failed at the start of talk %d", talk)
            message = f"{type(exc).__name__}: {exc}"
        finally:
            self._talk_starting = None
        if self.error is None:  # the robot was not lost meanwhile (that is reported already)
            self.error = f"robot failed at the start of talk {talk}: {message}"
            bus.publish_nowait(ErrorEvent(source=robot.name, message=message))
            bus.publish_nowait(LogMessage(level="error", message=f"run stopped: {self.error}"))
        bus.publish_nowait(ActivityFinished(name=script.name, talk=talk, status="failed"))
        self._keep(TalkResult(status="failed", error=message, variables=dict(self.config.variables)))
        return False


def run_session(config: SessionConfig) -> SessionResult:
    """Run a session synchronously (see the module docs); Ctrl-C stops it cleanly."""
    return Session(config).run()
