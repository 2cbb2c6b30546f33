"""The rule-file language: the paper's notation made into a small, checked language.

A rule file (``simulator/rules/<persona>.rules``) is a list of rules::

    # a comment
    rule mixed_emotion priority 15:
        all(emotion & happy|surprise|neutral,
            emotion & sad|fear|angry|disgust,
            none(positive_emotion | negative_emotion | neutral_emotion))
        then emit mixed_emotion

    rule louder_when_loud priority 20:
        all(sample & action == louder & volume == high)
        then emit robot_too_loud

    rule too_loud_is_bad priority 90:
        all(robot_too_loud, negative_emotion | emotion_worsened)
        then label bad

Grammar (``|`` is OR, ``&`` is AND, ``,`` separates the facts that must all be present)::

    rule     := 'rule' NAME 'priority' INT ':' 'all' '(' item (',' item)* ')' 'then' concl
    item     := 'none' '(' pattern ')' | pattern
    pattern  := kinds ('&' test)*            # one fact; kinds: NAME ('|' NAME)*
    test     := FIELD OP literal ('|' literal)*   # OP: == != < <= > >=  (alternatives with == / !=)
              | NAME ('|' NAME)*                  # shorthand for value == NAME|NAME (paper style)
    concl    := 'emit' NAME | 'label' ('good' | 'bad' | 'neutral')

Names may be quoted as in the paper (``'emotion' & 'happy'``). ``none(x)`` holds when no fact
``x`` is present. Priorities order the rules: a smaller number runs earlier. Rules run level by
level (all rules of one priority, then the next), so a rule sees exactly the facts derived by
rules of smaller priority numbers; referring to a fact that only a later (or the same) level
emits is an error. The first level that reaches a label ends the evaluation; if several label
rules of that level match, the one written first in the file wins.

Every problem is reported as ``FILE:LINE:COL: message`` (:class:`~framework.core.errors.ValidationError`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from framework.core.errors import Problem, ValidationError
from framework.interaction.features import LABELS
from simulator.expert_system.facts import BASE_FACTS

_TOKEN = re.compile(
    r"""
    (?P<ws>[ \t\r]+) | (?P<nl>\n) | (?P<comment>\#[^\n]*)
  | (?P<num>-?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*) | (?P<qname>'[A-Za-z_][A-Za-z0-9_]*')
  | (?P<op><=|>=|==|!=|<|>) | (?P<punct>[|&,():])
""",
    re.VERBOSE,
)

KEYWORDS = frozenset({"rule", "priority", "all", "none", "then", "emit", "label"})
OPS = ("==", "!=", "<", "<=", ">", ">=")

# durable_rules' limits, found by experiment with durable_rules 2.0.28 (docs/simulator.md, "Rule
# file limits"): an alpha node (one fact pattern) takes at most 256 joining rules, so 257 rules
# that share one pattern (e.g. ``all(sample)``, or the stage marker of one priority level) fail
# with "error code: 108"; one node takes at most ~128 alternatives (``a|b``), summed over the
# rules, beyond which it fails with "error code: 107" (and ~1,000 alternatives overflow Python's
# recursion limit while the ruleset is built). The language checks stricter bounds up front.
#: Rules in one file.
MAX_RULES = 256
#: ``|`` alternatives in one file (fact kinds ``a|b`` and values ``x == a|b``, counted per name).
MAX_ALTERNATIVES = 100
#: Size of a rule file.
MAX_RULE_FILE_BYTES = 1024 * 1024
#: Longest token an error message repeats; a longer one is described, not shown (it may be a
#: secret pasted into the file by mistake).
MAX_SHOWN_TOKEN = 32

# What a rule file starts with, after blank lines and comments: the word ``rule``.
_RULE_FILE_START = re.compile(r"(?:[ \t\r\n]+|\#[^\n]*)*(?:rule(?![A-Za-z0-9_])|\Z)")


def _shown(text: str) -> str:
    """A token as an error message may repeat it: short and printable, else only described."""
    if len(text) <= MAX_SHOWN_TOKEN and text.isprintable() and text.isascii():
        return repr(text)
    return f"a {len(text)}-character word"


@dataclass(frozen=True)
class Token:
    kind: str  # name | num | op | punct | eof
    text: str
    line: int
    col: int


@dataclass(frozen=True)
class Test:
    """``field OP value(s)`` on one fact."""

    field: str
    op: str
    values: tuple[str | float, ...]
    line: int
    col: int

    def text(self) -> str:
        vals = "|".join(str(v) for v in self.values)
        return f"{self.field} {self.op} {vals}"


@dataclass(frozen=True)
class Pattern:
    """One fact: its kind(s) and tests on its fields."""

    kinds: tuple[str, ...]
    tests: tuple[Test, ...]
    negated: bool
    line: int
    col: int

    def text(self) -> str:
        s = " | ".join(self.kinds)
        if self.tests:
            s += " & " + " & ".join(t.text() for t in self.tests)
        return f"none({s})" if self.negated else s


@dataclass(frozen=True)
class Rule:
    name: str
    priority: int
    patterns: tuple[Pattern, ...]
    conclusion: str  # "emit" | "label"
    target: str  # fact name or label
    index: int  # position in the file (0-based)
    line: int
    col: int
    file: str = ""

    def text(self) -> str:
        body = ", ".join(p.text() for p in self.patterns)
        return f"all({body}) then {self.conclusion} {self.target}"


@dataclass
class RuleFile:
    file: str
    rules: list[Rule] = field(default_factory=list)

    @property
    def levels(self) -> list[int]:
        return sorted({r.priority for r in self.rules})

    def dead_rules(self) -> list[Rule]:
        """Rules whose conclusion can never matter: they emit a fact that no rule uses (it is
        asserted and then ignored; labels never depend on it)."""
        used = {k for r in self.rules for p in r.patterns for k in p.kinds}
        return [r for r in self.rules if r.conclusion == "emit" and r.target not in used]

    def by_name(self, name: str) -> Rule:
        for r in self.rules:
            if r.name == name:
                return r
        raise KeyError(name)


class _Parser:
    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.tokens = self._tokenize(text)
        self.i = 0

    def _tokenize(self, text: str) -> list[Token]:
        if not _RULE_FILE_START.match(text):
            # Not a rule file (e.g. a credentials file given by mistake): say so without repeating
            # any of its content.
            raise ValidationError(
                [Problem(self.file, 1, 1, "not a rule file (expected 'rule NAME priority N:' or a comment)")]
            )
        out: list[Token] = []
        line, line_start, pos = 1, 0, 0
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            col = pos - line_start + 1
            if not m:
                raise ValidationError(
                    [Problem(self.file, line, col, f"unexpected character {_shown(text[pos])}")]
                )
            kind = m.lastgroup or ""
            if kind == "nl":
                line += 1
                line_start = m.end()
            elif kind == "qname":
                out.append(Token("name", m.group()[1:-1], line, col))
            elif kind not in ("ws", "comment"):
                out.append(Token(kind, m.group(), line, col))
            pos = m.end()
        out.append(Token("eof", "", line, pos - line_start + 1))
        return out

    # -------------------------------------------------------------- helpers
    def peek(self, k: int = 0) -> Token:
        return self.tokens[min(self.i + k, len(self.tokens) - 1)]

    def error(self, tok: Token, msg: str) -> ValidationError:
        found = "end of file" if tok.kind == "eof" else _shown(tok.text)
        return ValidationError([Problem(self.file, tok.line, tok.col, f"{msg}, found {found}")])

    def expect(self, text: str) -> Token:
        tok = self.peek()
        if tok.text != text or tok.kind == "eof":
            raise self.error(tok, f"expected {text!r}")
        self.i += 1
        return tok

    def name(self, what: str) -> Token:
        tok = self.peek()
        if tok.kind != "name" or tok.text in KEYWORDS:
            raise self.error(tok, f"expected {what}")
        self.i += 1
        return tok

    # -------------------------------------------------------------- grammar
    def parse(self) -> RuleFile:
        rf = RuleFile(self.file)
        while self.peek().kind != "eof":
            rf.rules.append(self.rule(len(rf.rules)))
        return rf

    def rule(self, index: int) -> Rule:
        start = self.expect("rule")
        name = self.name("a rule name")
        self.expect("priority")
        tok = self.peek()
        if tok.kind != "num" or not re.fullmatch(r"\d+", tok.text):
            raise self.error(tok, "expected an integer priority")
        self.i += 1
        priority = int(tok.text)
        self.expect(":")
        self.expect("all")
        self.expect("(")
        patterns = [self.item()]
        while self.peek().text == ",":
            self.i += 1
            patterns.append(self.item())
        self.expect(")")
        self.expect("then")
        tok = self.peek()
        if tok.text == "emit":
            self.i += 1
            target = self.name("the name of the fact to emit").text
            concl = "emit"
        elif tok.text == "label":
            self.i += 1
            lab = self.peek()
            if lab.text not in LABELS or lab.kind != "name":
                raise self.error(lab, f"expected a label ({', '.join(LABELS)})")
            self.i += 1
            target, concl = lab.text, "label"
        else:
            raise self.error(tok, "expected 'emit' or 'label' after 'then'")
        return Rule(
            name.text, priority, tuple(patterns), concl, target, index, start.line, start.col, self.file
        )

    def item(self) -> Pattern:
        tok = self.peek()
        if tok.text == "none" and tok.kind == "name":
            self.i += 1
            self.expect("(")
            p = self.pattern(negated=True, start=tok)
            self.expect(")")
            return p
        return self.pattern(negated=False, start=tok)

    def pattern(self, *, negated: bool, start: Token) -> Pattern:
        kinds = [self.name("a fact name").text]
        while self.peek().text == "|":
            self.i += 1
            kinds.append(self.name("a fact name after '|'").text)
        tests: list[Test] = []
        while self.peek().text == "&":
            self.i += 1
            tests.append(self.test())
        return Pattern(tuple(kinds), tuple(tests), negated, start.line, start.col)

    def test(self) -> Test:
        first = self.name("a field name or value")
        if self.peek().kind == "op":
            op = self.peek().text
            self.i += 1
            values = [self.literal()]
            while self.peek().text == "|":
                self.i += 1
                values.append(self.literal())
            return Test(first.text, op, tuple(values), first.line, first.col)
        values2: list[str | float] = [first.text]
        while self.peek().text == "|":
            self.i += 1
            values2.append(self.name("a value after '|'").text)
        return Test("value", "==", tuple(values2), first.line, first.col)

    def literal(self) -> str | float:
        tok = self.peek()
        if tok.kind == "num":
            self.i += 1
            return float(tok.text)
        if tok.kind == "name" and tok.text not in KEYWORDS:
            self.i += 1
            return tok.text
        raise self.error(tok, "expected a number or a value name")


def _check_limits(rf: RuleFile) -> list[Problem]:
    """durable_rules' limits (see :data:`MAX_RULES`), at the rule or test that crosses them."""
    if len(rf.rules) > MAX_RULES:
        r = rf.rules[MAX_RULES]
        return [
            Problem(
                rf.file,
                r.line,
                r.col,
                f"more than {MAX_RULES} rules in one file (durable_rules "
                f"cannot build more; this file has {len(rf.rules)})",
            )
        ]
    total = 0
    for r in rf.rules:
        for p in r.patterns:
            items: list[tuple[int, int, int]] = [(len(p.kinds), p.line, p.col)]
            items += [(len(t.values), t.line, t.col) for t in p.tests if t.op == "=="]
            for n, line, col in items:
                total += n if n > 1 else 0
                if total > MAX_ALTERNATIVES:
                    return [
                        Problem(
                            rf.file,
                            line,
                            col,
                            f"more than {MAX_ALTERNATIVES} '|' alternatives in "
                            "one file (durable_rules cannot build more); split them into rules "
                            "that emit a shared fact",
                        )
                    ]
    return []


def _check(rf: RuleFile) -> list[Problem]:
    """Static checks: limits, names, fields, values, and the priority hierarchy."""
    problems: list[Problem] = _check_limits(rf)
    if problems:
        return problems
    seen: dict[str, Rule] = {}
    emitted_at: dict[str, int] = {}  # fact -> smallest priority that emits it
    for r in rf.rules:
        if r.name in seen:
            problems.append(
                Problem(
                    rf.file,
                    r.line,
                    r.col,
                    f"duplicate rule name {_shown(r.name)} (first at line {seen[r.name].line})",
                )
            )
        seen.setdefault(r.name, r)
        if r.conclusion == "emit":
            if r.target in BASE_FACTS:
                problems.append(
                    Problem(
                        rf.file,
                        r.line,
                        r.col,
                        f"rule {r.name}: cannot emit {_shown(r.target)}, it is a base fact",
                    )
                )
            emitted_at[r.target] = min(r.priority, emitted_at.get(r.target, r.priority))
    for r in rf.rules:
        if not any(not p.negated for p in r.patterns):
            problems.append(
                Problem(
                    rf.file,
                    r.line,
                    r.col,
                    f"rule {r.name}: needs at least one fact that is present (not only none(...))",
                )
            )
        for p in r.patterns:
            base = [k for k in p.kinds if k in BASE_FACTS]
            if base and len(base) != len(p.kinds):
                problems.append(
                    Problem(
                        rf.file,
                        p.line,
                        p.col,
                        f"cannot mix base facts ({', '.join(base)}) and derived facts in one pattern",
                    )
                )
                continue
            if len(set(base)) > 1:
                problems.append(Problem(rf.file, p.line, p.col, "one pattern matches one base fact kind"))
                continue
            if base:
                fields = BASE_FACTS[base[0]]
                for t in p.tests:
                    if t.field not in fields:
                        known = sorted(fields)
                        hint = (
                            ", ".join(known)
                            if len(known) < 12
                            else "see docs/simulator.md (feature names, pos_after, d_contact, "
                            "action, volume, ...)"
                        )
                        problems.append(
                            Problem(
                                rf.file,
                                t.line,
                                t.col,
                                f"{base[0]} has no field {_shown(t.field)} (known: {hint})",
                            )
                        )
                        continue
                    allowed = fields[t.field]
                    if allowed is None:  # numeric
                        if any(isinstance(v, str) for v in t.values):
                            problems.append(
                                Problem(
                                    rf.file, t.line, t.col, f"{t.field} is a number: compare it with a number"
                                )
                            )
                        elif len(t.values) > 1 and t.op not in ("==", "!="):
                            problems.append(
                                Problem(
                                    rf.file,
                                    t.line,
                                    t.col,
                                    f"alternatives ('|') only work with == and != (in {t.text()})",
                                )
                            )
                    else:
                        if t.op not in ("==", "!="):
                            problems.append(
                                Problem(
                                    rf.file,
                                    t.line,
                                    t.col,
                                    f"{t.field} is a category: use == or != (not {t.op})",
                                )
                            )
                        bad = [_shown(str(v)) for v in t.values if v not in allowed]
                        if bad:
                            problems.append(
                                Problem(
                                    rf.file,
                                    t.line,
                                    t.col,
                                    f"{t.field} cannot be {bad[0]} (known: {', '.join(allowed)})",
                                )
                            )
                continue
            for k in p.kinds:
                if k not in emitted_at:
                    problems.append(
                        Problem(
                            rf.file,
                            p.line,
                            p.col,
                            f"rule {r.name}: fact {_shown(k)} is neither a base fact "
                            f"({', '.join(BASE_FACTS)}) nor emitted by any rule",
                        )
                    )
                elif emitted_at[k] >= r.priority:
                    problems.append(
                        Problem(
                            rf.file,
                            p.line,
                            p.col,
                            f"rule {r.name} (priority {r.priority}) uses fact {_shown(k)}, "
                            f"which is first emitted at priority {emitted_at[k]}: a rule "
                            "can only use facts of earlier levels (smaller numbers)",
                        )
                    )
            if p.tests:
                t = p.tests[0]
                problems.append(
                    Problem(
                        rf.file, t.line, t.col, f"derived fact {_shown(p.kinds[0])} has no fields to test"
                    )
                )
    if rf.rules and not any(r.conclusion == "label" for r in rf.rules):
        problems.append(Problem(rf.file, 1, 1, "no rule concludes a label (then label good|bad|neutral)"))
    if not rf.rules:
        problems.append(Problem(rf.file, 1, 1, "rule file has no rules"))
    return problems


def parse_rules(text: str, file: str = "<rules>") -> RuleFile:
    """Parse and check rule text; raises :class:`ValidationError` (FILE:LINE:COL) on problems."""
    rf = _Parser(text, file).parse()
    problems = _check(rf)
    if problems:
        raise ValidationError(problems)
    return rf


def load_rules(path: str | Path) -> RuleFile:
    """Parse and check a rule file."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_RULE_FILE_BYTES:
            raise ValidationError(
                [Problem(str(p), 1, 1, f"rule file is larger than {MAX_RULE_FILE_BYTES // 1024} KiB")]
            )
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else f"not UTF-8 text ({exc.reason})"
        raise ValidationError([Problem(str(p), 1, 1, f"cannot read rule file: {reason}")]) from None
    return parse_rules(text, str(p))
