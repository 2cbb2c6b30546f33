"""The plug-in registry: lazy entry points, one option binder, one message style."""

from __future__ import annotations

from typing import Any

import pytest

from framework.core.errors import ConfigError
from framework.core.registry import REQUIRED, Plugin, Registry
from framework.decision.module import DECISION_MODULES
from framework.interaction.action import ACTIONS
from framework.learning.user_models.base import USER_MODELS


class Greeter(Plugin):
    name = "greeter"

    def __init__(
        self,
        greeting: str = "hello",
        times: int = 1,
        ratio: float = 0.5,
        loud: bool = False,
        seed: int = 0,
        target: Any = REQUIRED,
    ) -> None:
        self.greeting, self.times, self.ratio, self.loud, self.seed, self.target = (
            greeting,
            times,
            ratio,
            loud,
            seed,
            target,
        )


@pytest.fixture
def registry() -> Registry[type[Greeter]]:
    reg: Registry[type[Greeter]] = Registry("greeter")
    reg.register_class(Greeter)
    return reg


def test_defaults_are_declared_once_from_the_constructor() -> None:
    assert dict(Greeter.defaults) == {
        "greeting": "hello",
        "times": 1,
        "ratio": 0.5,
        "loud": False,
        "seed": 0,
        "target": REQUIRED,
    }


def test_build_merges_defaults_provided_and_options(registry: Registry[type[Greeter]]) -> None:
    g = registry.build("greeter", {"times": 3, "target": "Alex"}, provided={"seed": 7, "bus": object()})
    assert (g.greeting, g.times, g.seed, g.target) == ("hello", 3, 7, "Alex")  # 'bus' is not declared
    g = registry.build("greeter", {"seed": 1, "target": "x"}, provided={"seed": 7})
    assert g.seed == 1  # what the user says wins over what the run provides
    assert registry.build("greeter", {"ratio": 2, "target": "x"}).ratio == 2  # an int is a number


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"tims": 2, "target": "x"},
            "greeter 'greeter' does not take option 'tims'; did you mean 'times'? "
            "(it takes: greeting, loud, ratio, seed, target, times)",
        ),
        ({"times": "2", "target": "x"}, "greeter 'greeter': option 'times' must be an integer (got '2')"),
        ({"times": True, "target": "x"}, "greeter 'greeter': option 'times' must be an integer (got True)"),
        ({"loud": 1, "target": "x"}, "greeter 'greeter': option 'loud' must be true or false (got 1)"),
        ({}, "greeter 'greeter' needs option(s) target"),
    ],
)
def test_bad_options_are_one_line_errors(
    registry: Registry[type[Greeter]], options: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError) as info:
        registry.build("greeter", options)
    assert str(info.value) == message


def test_reserved_options_are_provided_only(registry: Registry[type[Greeter]]) -> None:
    """A reserved option comes from the run (``provided``), never from the user: not listed, refused."""
    g = registry.build("greeter", {"target": "x"}, provided={"seed": 7}, reserved=("seed",))
    assert g.seed == 7
    with pytest.raises(ConfigError) as info:
        registry.build("greeter", {"seed": 1, "target": "x"}, provided={"seed": 7}, reserved=("seed",))
    assert str(info.value) == (
        "greeter 'greeter' does not take option 'seed' (it takes: greeting, loud, ratio, target, times)"
    )


def test_unknown_name_lists_every_plugin_with_a_suggestion() -> None:
    with pytest.raises(ConfigError) as info:
        DECISION_MODULES.get("mcp")
    message = str(info.value)
    assert message.startswith("unknown decision module 'mcp'; did you mean 'mpc'? (available: ")
    assert {"fixed", "mpc", "random", "remote"} <= set(message.split("available: ")[1][:-1].split(", "))


def test_built_ins_come_through_the_package_entry_points() -> None:
    assert {"fixed", "mpc", "random", "remote"} <= set(DECISION_MODULES.names())
    assert {"dt", "rf", "adaboost", "knn", "lgbm", "random", "one_rule"} <= set(USER_MODELS.names())
    assert {"say", "ask", "louder", "gesture"} <= set(ACTIONS.names())


def test_every_built_in_decision_module_and_user_model_declares_its_options() -> None:
    for registry in (DECISION_MODULES, USER_MODELS):
        for name, cls in registry.items():
            assert isinstance(getattr(cls, "defaults", None), type(Plugin.defaults)), name
    assert DECISION_MODULES.get("mpc").defaults["horizon"] == 1
    assert USER_MODELS.get("lgbm").defaults["num_leaves"] == 80
