"""Bad input files (issue 11): each is one clear line naming the file, a non-zero exit, in
bounded time and memory; nothing of a file that is not of the expected kind is echoed; output
files get the umask's mode. Probes that could hang or exhaust memory run ``hri`` in a
subprocess with a timeout and a memory limit, so a regression fails the test, not the suite."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from framework.core.errors import DatasetError, ValidationError
from simulator.behaviour.persona import PERSONA_DIR, load_persona_file
from simulator.expert_system.language import parse_rules
from tests.support.paths import INTERVIEW, REPO_ROOT

SCRIPT = str(INTERVIEW)
MEMORY_LIMIT = 1536 * 1024 * 1024  # the probes used > 3 GB before the fix


def _limit_memory() -> None:  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def hri(*argv: str, timeout: float = 120.0, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``hri ARGV`` in a child process, bounded in time and address space."""
    return subprocess.run(
        [sys.executable, "-m", "framework.cli.main", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_limit_memory,
        cwd=cwd or REPO_ROOT,
        env={**os.environ, "HRI_BACKGROUND_COMPILE": "0"},
    )


def one_clear_line(proc: subprocess.CompletedProcess[str], *fragments: str) -> str:
    assert proc.returncode not in (0, None), proc
    err = (proc.stdout + proc.stderr).strip()
    assert "Traceback" not in err and "internal error" not in err, err
    for f in fragments:
        assert f in err, err
    return err


def persona(tmp_path: Path, *edits: tuple[str, str], name: str = "p.yaml") -> Path:
    text = (PERSONA_DIR / "talkative.yaml").read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------------------------- personas
def test_persona_naming_a_missing_rule_file_is_one_line(tmp_path: Path) -> None:
    p = persona(tmp_path, ("name: talkative", "name: nobody_here"))
    proc = hri("run", SCRIPT, "--persona", str(p), "--decision", "random", "-q", "--talks", "1")
    err = one_clear_line(proc, str(p), "no rule file", "nobody_here.rules")
    assert len(err.splitlines()) == 1, err


@pytest.mark.parametrize(
    "old,new,where",
    [
        ("utterances: [2, 5]", "utterances: [2, 500000000]", "speech/utterances/1"),  # > 3 GB before
        ("  rate_hz: 2.0 ", "  rate_hz: 1000000.0 ", "gaze/rate_hz"),
        ("  rate_hz: 2.0 ", "  rate_hz: 0.0000001 ", "gaze/rate_hz"),  # hung for 60 s before
        ("silence_s: 2.0", "silence_s: 100000000.0", "speech/silence_s"),
        ("silence_s: 2.0", "silence_s: 0.0000001", "speech/silence_s"),
        ("silence_s: 2.0", "silence_s: .nan", "speech/silence_s"),
        ("mean_s: 30.0", "mean_s: .inf", "speech/mean_s"),
        ("question_rate: 0.06", "question_rate: 1000000", "question_rate"),
    ],
)
def test_absurd_persona_numbers_are_refused_up_front(tmp_path: Path, old: str, new: str, where: str) -> None:
    p = persona(tmp_path, (old, new))
    with pytest.raises(ValidationError) as info:
        load_persona_file(p)
    assert any(str(pr).startswith(f"{p}:") and where in str(pr) for pr in info.value.problems), info.value
    proc = hri("run", SCRIPT, "--persona", str(p), "--decision", "random", "-q", "--talks", "1", timeout=60)
    one_clear_line(proc, str(p), where)


def test_exponent_numbers_yaml_reads_as_text_get_a_hint(tmp_path: Path) -> None:
    p = persona(tmp_path, ("  rate_hz: 2.0 ", "  rate_hz: 1.0e9 "))
    with pytest.raises(ValidationError) as info:
        load_persona_file(p)
    assert "gaze/rate_hz: '1.0e9' is not of type 'number' (YAML reads 1.0e9 as text; write 1.0e+9)" in str(
        info.value
    ), info.value


def test_generate_help_lists_every_shipped_persona() -> None:
    from framework.cli.main import build_parser

    help_text = " ".join(
        build_parser()._subparsers._group_actions[0].choices["generate"].format_help().split()
    )
    shipped = sorted(f.stem for f in PERSONA_DIR.glob("*.yaml"))
    assert len(shipped) >= 6
    assert f"persona name ({', '.join(shipped)})" in help_text, help_text


def test_lookahead_persona_fields_and_phrases_are_bounded(tmp_path: Path) -> None:
    inter = "".join(
        f"  - {{when: {{volume: high, pitch: low}}, score: 1, strength: {i}}}\n" for i in range(40)
    )
    p = persona(
        tmp_path,
        ("reaction:\n", f"interactions:\n{inter}reaction:\n"),
        ("idle_penalty: 0.25", "idle_penalty: 0.25\n  change_penalty: 1000"),
        (
            "gesture: {level: vivid, strength: 1.0}",
            "gesture: {strength: 1.0, values: {calm: 5, normal: 0, vivid: 1}}",
        ),
    )
    (tmp_path / "q.yaml").write_text(
        p.read_text() + "phrases: {answers: ['" + "x" * 600 + "'], questions: [a]}\n"
    )
    for f in (p, tmp_path / "q.yaml"):
        with pytest.raises(ValidationError) as info:
            load_persona_file(f)
        msgs = "\n".join(map(str, info.value.problems))
        if f == p:
            assert (
                "interactions" in msgs
                and "change_penalty" in msgs
                and "values/calm" in msgs
                and len(msgs) < 2000
            ), msgs
        else:
            assert "phrases/answers/0" in msgs, msgs


def test_shipped_personas_are_within_the_documented_ranges() -> None:
    for f in sorted(PERSONA_DIR.glob("*.yaml")):
        load_persona_file(f)
    doc = (REPO_ROOT / "docs" / "simulator.md").read_text()
    assert "Persona ranges" in doc


# ---------------------------------------------------------------------------------- rule files
def _rules(n: int) -> str:
    body = "".join(
        f"rule r{i} priority 10: all(sample & pos_after >= 0.{i % 10}) then emit f{i % 5}\n" for i in range(n)
    )
    return body + "rule fallback priority 99: all(sample) then label neutral\n"


def test_rule_file_over_durable_rules_limit_is_one_line(tmp_path: Path) -> None:
    from simulator.expert_system.language import MAX_RULES

    f = tmp_path / "many.rules"
    f.write_text(_rules(300))  # 'Could not create ruleset, error code: 108' before
    proc = hri("rules", str(f), "--plain", timeout=60)
    err = one_clear_line(proc, f"{f}:{MAX_RULES + 1}:1:", f"more than {MAX_RULES} rules")
    assert "error code" not in err
    f.write_text(_rules(MAX_RULES - 1))  # the limit itself builds
    from simulator.expert_system.engine import RuleEngine

    assert len(RuleEngine.from_file(f).rules.rules) == MAX_RULES


def test_rule_with_deeply_nested_alternatives_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "alts.rules"
    f.write_text(
        "rule a priority 10: all(sample & action == "
        + "|".join(["louder"] * 3000)
        + ") then label good\nrule b priority 99: all(sample) then label neutral\n"
    )
    proc = hri("rules", str(f), "--plain", timeout=60)  # RecursionError before
    err = one_clear_line(proc, f"{f}:1:", "alternatives")
    assert "Recursion" not in err


def test_alternatives_spread_over_rules_are_counted(tmp_path: Path) -> None:
    from simulator.expert_system.language import parse_rules

    text = (
        "".join(
            f"rule r{i} priority 10: all(sample & action == louder|quieter|faster|slower|higher) "
            f"then emit f{i}\n"
            for i in range(30)
        )
        + "rule d priority 99: all(sample) then label neutral\n"
    )
    with pytest.raises(ValidationError, match="more than 100 '|' alternatives"):  # error code 107 before
        parse_rules(text, "x.rules")


TOKEN = "ghp_SUPERSECRETTOKEN1234567890"


@pytest.mark.parametrize(
    "argv",
    [
        ("generate", "--sims", "1", "--rules", "{f}", "--out", "{out}"),
        ("rules", "{f}", "--plain"),
        ("explain", "--sim", "0", "--round", "1", "--rules", "{f}"),
    ],
)
def test_rule_errors_never_echo_a_file_that_is_not_a_rule_file(tmp_path: Path, argv: tuple[str, ...]) -> None:
    f = tmp_path / "token.txt"
    f.write_text(f"{TOKEN}\n")
    out = tmp_path / "z.csv"
    proc = hri(*(a.format(f=f, out=out) for a in argv), timeout=60)
    err = one_clear_line(proc, f"{f}:1:1: not a rule file")
    assert TOKEN not in err and "ghp" not in err, err
    assert len(err.splitlines()) == 1, err


def test_rule_errors_show_only_short_printable_words() -> None:
    long_word = "ghp_" + "A" * 36  # inside a real rule file: described, not repeated
    for text in (
        f"# rules\nrule a priority 10:\n  all(sample) then {long_word}\n",
        f"rule a priority 10: all({long_word}) then label bad\n",
        f"rule a priority 10: all(sample & {long_word} > 1) then label bad\n",
    ):
        with pytest.raises(ValidationError) as info:
            parse_rules(text, "x.rules")
        assert long_word not in str(info.value) and "40-character word" in str(info.value), info.value
    with pytest.raises(ValidationError, match="found 'shout'"):  # a short word is still shown
        parse_rules("rule a priority 10: all(sample) then shout x\n", "x.rules")


# ---------------------------------------------------------------------------------- datasets
def _dataset(tmp_path: Path) -> tuple[Path, list[str]]:
    from framework.learning.dataset import write_dataset
    from simulator.batch.datasets import generate_dataset

    p = tmp_path / "d.csv"
    write_dataset(generate_dataset(1, seed=0, workers=1), p)
    return p, p.read_text().splitlines()


def test_dataset_with_a_huge_integer_is_one_line(tmp_path: Path) -> None:
    from framework.learning.dataset import HEADER, read_dataset

    p, lines = _dataset(tmp_path)
    cells = lines[1].split(",")
    cells[HEADER.index("meta_seed")] = "9" * 40  # OverflowError before
    p.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    with pytest.raises(
        DatasetError, match=r"d.csv:2:\d+: meta_seed = '9+\.\.\.' \(expected a 64-bit integer\)"
    ):
        read_dataset(p)
    proc = hri("train", "--data", str(p), "--model", "one_rule", "--out", str(tmp_path / "m.hrimodel"))
    one_clear_line(proc, f"{p}:2:", "64-bit integer")


def test_dataset_errors_never_echo_a_file_that_is_not_a_dataset(tmp_path: Path) -> None:
    from framework.learning.dataset import read_dataset

    secret = tmp_path / "secret.txt"
    secret.write_text("admin:HUNTER2-HASH:20228:0:99999:7:::\nuser:OTHER-HUNTER2,x\n")
    with pytest.raises(DatasetError) as info:
        read_dataset(secret)
    assert "HUNTER2" not in str(info.value) and "admin" not in str(info.value)
    assert str(info.value).startswith(f"{secret}:1:1: ")
    big = tmp_path / "big.bin"
    big.write_bytes(b"\xff" * (2 * 1024 * 1024))  # not read whole: the first line is not a header
    with pytest.raises(DatasetError, match="not a dataset"):
        read_dataset(big)


# ---------------------------------------------------------------------------------- scripts
def test_include_of_a_non_script_never_echoes_its_content(tmp_path: Path) -> None:
    secret = tmp_path / "shadow"
    secret.write_text("admin:$6$HUNTER2-HASH:20228:0:99999:7::\ndaemon:*:20228:0:99999:7::\n")
    (tmp_path / "shadow.yaml").write_text(secret.read_text())
    for target in (str(secret), "shadow.yaml"):
        s = tmp_path / "s.yaml"
        s.write_text(f"version: 1\nname: x\nsteps:\n  - include: {target}\n")
        proc = hri("validate", str(s), timeout=60)
        err = one_clear_line(proc)
        assert "HUNTER2" not in err and "admin" not in err and "daemon" not in err, err
        assert len(err.splitlines()) == 1, err


def test_include_of_something_that_is_not_a_regular_file(tmp_path: Path) -> None:
    s = tmp_path / "s.yaml"
    for target, what in (("/dev/zero", "not a regular file"), (str(tmp_path), "not a regular file")):
        s.write_text(f"version: 1\nname: x\nsteps:\n  - include: {target}\n")
        err = one_clear_line(hri("validate", str(s), timeout=60), f"cannot include '{target}': {what}")
        assert "no such file" not in err, err
    s.write_text("version: 1\nname: x\nsteps:\n  - include: nowhere.yaml\n")
    one_clear_line(hri("validate", str(s), timeout=60), "cannot include 'nowhere.yaml': no such file")


# ---------------------------------------------------------------------------------- file modes
@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_output_files_get_the_umask_mode(tmp_path: Path, umask: int, mode: int) -> None:
    from framework.experiments.runner import write_json_atomic
    from framework.learning.dataset import atomic_write_text
    from framework.learning.training import train_model
    from framework.learning.user_models import save_model
    from simulator.batch.datasets import generate_dataset

    old = os.umask(umask)
    try:
        ds = generate_dataset(4, seed=0, workers=1, out=tmp_path / "gen.csv")
        atomic_write_text(tmp_path / "t.txt", "x")
        write_json_atomic(tmp_path / "r.json", {"a": 1})
        save_model(train_model(ds, "one_rule", {}, seed=0).model, tmp_path / "m.hrimodel")
    finally:
        os.umask(old)
    for name in ("gen.csv", "t.txt", "r.json", "m.hrimodel"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode, name
