"""Who takes part in a run: the robot, chosen by the robot URL, and the person in front of it.

* ``sim`` (the default) - the simulated Pepper (:class:`~simulator.live.pepper.SimulatedPepper`)
  with the simulated user (persona, individual, seed) sitting in front of it as a
  :class:`~simulator.live.participant.SimulatedParticipant`; the user's expert system labels every
  decision (the run's judge).
* a robot URL - the backend registered for the URL's scheme in
  :data:`~framework.interaction.robot.ROBOTS` (``naoqi://nao@IP`` for NAOqi 2.9,
  ``naoqi+tcp://IP:9559`` for NAOqi 2.5 or a stand-in robot; see ``docs/pepper.md``), built with
  the URL, the password file and the robot options. The person is a real one (or a stand-in's
  simulated user, out of the run's reach): no participant, no judge (feedback labels are None;
  the MPC learns from the reward alone), and the run needs a wall clock.

Building a cast touches no robot: a URL, password or option problem, or a machine without the
backend's client library, fails here with one line, before the run starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.core.errors import ConfigError
from framework.interaction.robot import ROBOTS, RobotBackend
from simulator.live.participant import SimulatedParticipant
from simulator.live.pepper import SimulatedPepper

if TYPE_CHECKING:
    from framework.decision.episode import Judge

#: The simulated robot (the default of ``hri run --robot``).
SIMULATED = "sim"
#: The decision modules' ``person`` in a run on a robot (who sits there is not known to the run).
ROBOT_PERSON = "participant"
#: What the run itself gives a robot backend (not robot options).
_PROVIDED = ("url", "password_file")


@dataclass
class Cast:
    """The robot of a run and, in simulation, the simulated person in front of it."""

    robot: RobotBackend
    #: The decision modules' ``person`` (the simulated user's id, or :data:`ROBOT_PERSON`).
    person: str
    participant: SimulatedParticipant | None = None
    judge: Judge | None = None
    #: The robot URL as it may be shown (password masked), or :data:`SIMULATED`.
    shown: str = SIMULATED

    @property
    def simulated(self) -> bool:
        return self.participant is not None


def robot_scheme(robot: str) -> str | None:
    """None for the simulated robot, else the robot URL's scheme (lower case)."""
    text = robot.strip()
    if text.lower() in (SIMULATED, f"{SIMULATED}://"):
        return None
    scheme, sep, _ = text.partition("://")
    if not sep or not scheme:
        raise ConfigError(
            f"bad robot URL: no scheme; expected {SIMULATED} (the simulated Pepper) or a robot "
            f"URL such as naoqi://nao@HOST or naoqi+tcp://HOST:9559"
        )
    return scheme.lower()


def make_cast(
    robot: str = SIMULATED,
    *,
    persona: str = "talkative",
    individual: int | None = None,
    seed: int = 0,
    password_file: str | Path | None = None,
    options: Mapping[str, Any] | None = None,
) -> Cast:
    """The cast of a run on ``robot`` (see the module docs)."""
    scheme = robot_scheme(robot)
    if scheme is None:
        if password_file is not None or options:
            raise ConfigError(
                "a robot password file and robot options need a robot URL (the simulated Pepper takes none)"
            )
        # heavy: durable_rules (the simulated user's expert system), only a simulated run needs it
        from simulator.user.persona_user import create_user

        user = create_user(persona, individual, seed)  # a bad persona fails before the run
        return Cast(
            robot=SimulatedPepper(),
            person=user.person_id,
            participant=SimulatedParticipant(user),
            judge=user.judge_feedback,
        )
    given = dict(options or {})
    for key in _PROVIDED:
        if key in given:
            raise ConfigError(f"robot option {key!r} is not an option: it comes with the robot URL")
    if scheme not in ROBOTS:
        known = ", ".join(f"{n}://" for n in ROBOTS.names())
        raise ConfigError(
            f"bad robot URL: no robot backend for {scheme}:// (available: {SIMULATED}, {known})"
        )
    backend = ROBOTS.build(
        scheme,
        given,
        provided={"url": robot, "password_file": None if password_file is None else str(password_file)},
        reserved=_PROVIDED,
    )
    if not isinstance(backend, RobotBackend):
        raise ConfigError(
            f"robot backend {scheme!r} did not build a RobotBackend (got {type(backend).__name__})"
        )
    shown = str(getattr(backend, "url", f"{scheme}://..."))  # backends mask their password in str()
    return Cast(robot=backend, person=ROBOT_PERSON, shown=shown)
