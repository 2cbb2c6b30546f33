"""A stand-in Pepper: stand-in NAOqi services over real libqi, driven by the simulated user.

:class:`~simulator.standin.server.StandInRobot` hosts the NAOqi services the backend
(:mod:`framework.robots.naoqi`) uses, with NAOqi's method names and positional signatures
(:mod:`simulator.standin.services`); what the robot is told to say and how reaches the person
(:mod:`simulator.standin.person`: the simulated user, or scripted reactions in tests), whose
reactions come back as ALMemory data and events, as a real robot's perception would put them.
``hri robot serve --listen tcp://127.0.0.1:PORT`` runs one; ``hri run SCRIPT --robot
naoqi+tcp://127.0.0.1:PORT --speed N`` then runs a script across the libqi boundary.

Needs ``qi`` (``pip install 'adaptive-hri[pepper]'``), imported when a stand-in starts.
"""

from simulator.standin.person import (
    PersonDriver,
    ScriptedPersonDriver,
    SimulatedPersonDriver,
    naoqi_effects,
)
from simulator.standin.server import Call, StandInRobot

__all__ = [
    "Call",
    "PersonDriver",
    "ScriptedPersonDriver",
    "SimulatedPersonDriver",
    "StandInRobot",
    "naoqi_effects",
]
