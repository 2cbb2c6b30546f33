"""``hri run --robot``: what is refused before anything connects, on every platform (no ``qi`` needed).

Each case is one line on stderr, a non-zero exit, and never the password.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from framework.app.robots import SIMULATED, make_cast, robot_scheme
from framework.cli.main import main
from framework.core.errors import ConfigError
from framework.robots.naoqi import bridge
from framework.robots.naoqi.errors import QiUnavailable
from tests.support.paths import ACTIVITY_SCRIPTS

SCRIPT = str(ACTIVITY_SCRIPTS / "quiz.yaml")
SECRET = "Zq8-SECRET-pw"


def hri(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1, captured.err
    assert SECRET not in captured.out + captured.err and "Zq8" not in captured.out + captured.err
    return rc, lines[0]


@pytest.mark.parametrize(
    ("robot", "expected"),
    [
        (f"naoqi://nao:{SECRET}@host:99999", "error: bad robot URL: the port must be a number 1..65535"),
        (f"naoqi+tcp://nao:{SECRET}@host", "error: bad robot URL: naoqi+tcp:// connects without a login"),
        (f"nao:{SECRET}@10.0.0.1", "error: bad robot URL: no scheme"),
        (f"ros://nao:{SECRET}@10.0.0.1", "error: bad robot URL: no robot backend for ros://"),
    ],
)
def test_bad_robot_urls(robot: str, expected: str, capsys: pytest.CaptureFixture[str]) -> None:
    rc, line = hri(["run", SCRIPT, "--robot", robot, "--decision", "random"], capsys)
    assert rc == 2 and line.startswith(expected), line


def test_no_password_names_every_source_and_the_flag(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("HRI_ROBOT_PASSWORD", raising=False)
    rc, line = hri(["run", SCRIPT, "--robot", "naoqi://nao@10.0.0.1", "--decision", "random"], capsys)
    assert rc == 2 and line.startswith("error: no password for the robot login")
    assert "$HRI_ROBOT_PASSWORD" in line and line.endswith("; or with --robot-password-file FILE")


def test_a_readable_password_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pw = tmp_path / "pw"
    pw.write_text(SECRET)
    pw.chmod(0o644)
    rc, line = hri(
        [
            "run",
            SCRIPT,
            "--robot",
            "naoqi://nao@10.0.0.1",
            "--robot-password-file",
            str(pw),
            "--decision",
            "random",
        ],
        capsys,
    )
    assert rc == 2 and "readable by other users" in line and "chmod 600" in line


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        ("max_volum=0.5", "option 'max_volum'; did you mean 'max_volume'?"),
        ("max_volume=1.5", "options 'min_volume' and 'max_volume' must satisfy 0 < min_volume <= max_volume"),
        ("emotion_source=voice", "option 'emotion_source' must be 'face_characteristics' or 'mood'"),
        ('optional_services=["ALNothing"]', "not a service the backend uses: ALNothing"),
        ("url=naoqi+tcp://elsewhere", "robot option 'url' is not an option: it comes with the robot URL"),
    ],
)
def test_bad_robot_options(option: str, expected: str, capsys: pytest.CaptureFixture[str]) -> None:
    rc, line = hri(
        ["run", SCRIPT, "--robot", "naoqi+tcp://10.0.0.1", "--robot-option", option, "--decision", "random"],
        capsys,
    )
    assert rc == 2 and expected in line, line


def test_the_options_listed_are_those_that_can_be_given(capsys: pytest.CaptureFixture[str]) -> None:
    rc, line = hri(
        ["run", SCRIPT, "--robot", "naoqi+tcp://10.0.0.1", "--robot-option", "foo=1", "--decision", "random"],
        capsys,
    )
    assert rc == 2 and "does not take option 'foo' (it takes: animated_speech, " in line, line
    takes = line.split("(it takes: ", 1)[1].rstrip(")").split(", ")
    assert "max_volume" in takes and "url" not in takes and "password_file" not in takes  # from the URL


def test_options_reach_the_backend() -> None:
    if not bridge.qi_supported_here():
        pytest.skip(f"building a NAOqi robot needs 'qi', which exists for {bridge.QI_PLATFORMS} only")
    cast = make_cast(
        "naoqi+tcp://10.0.0.1",
        options={"max_volume": 0.6, "human_contact_s": [2, 4], "optional_services": ["ALMood"]},
    )
    config = cast.robot.config  # type: ignore[attr-defined]
    assert (config.max_volume, config.human_contact_s, config.optional_services) == (
        0.6,
        (2, 4),
        frozenset({"ALMood"}),
    )
    assert cast.participant is None and cast.judge is None and cast.person == "participant"
    assert cast.shown == "naoqi+tcp://10.0.0.1:9559"


def test_the_simulated_user_belongs_to_the_simulation(capsys: pytest.CaptureFixture[str]) -> None:
    rc, line = hri(["run", SCRIPT, "--robot", "naoqi+tcp://10.0.0.1", "--persona", "anxious"], capsys)
    assert rc == 2 and line.startswith("error: --persona and --individual choose the simulated user")
    with pytest.raises(ConfigError, match="need a robot URL"):
        make_cast(SIMULATED, options={"max_volume": 0.5})


def test_sim_is_the_default_robot() -> None:
    assert robot_scheme("sim") is None and robot_scheme("SIM") is None and robot_scheme("sim://") is None
    assert robot_scheme("Naoqi+TCP://h") == "naoqi+tcp"
    cast = make_cast()
    assert cast.simulated and cast.judge is not None and type(cast.robot).__name__ == "SimulatedPepper"


def test_without_qi_one_line_says_what_is_supported(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "qi", None)  # import qi -> ImportError, as where no wheel exists
    monkeypatch.setattr(bridge, "qi_supported_here", lambda: False)
    rc, line = hri(["run", SCRIPT, "--robot", "naoqi+tcp://10.0.0.1", "--decision", "random"], capsys)
    assert rc == 2 and line.startswith(
        "error: the NAOqi backend needs the 'qi' package (LibQi Python "
        "bindings), which is not available for this platform ("
    )
    assert line.endswith(f"qi exists for {bridge.QI_PLATFORMS} only")
    monkeypatch.setattr(bridge, "qi_supported_here", lambda: True)  # a platform with a wheel: install it
    with pytest.raises(QiUnavailable, match=r"install it with: pip install 'adaptive-hri\[pepper\]'"):
        bridge.import_qi()
