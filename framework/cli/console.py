"""The rich consoles of the command line (transcript, tables, progress, messages).

On a terminal a console behaves as rich's does. Output that is not a terminal (a file, a pipe,
a test's captured stream) is plain text: no colours or control codes, and no line is wrapped
or cut at any width (rich would wrap at 80 columns, splitting paths and utterances mid-word);
rules (the transcript's talk headings) stay 80 characters long.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console

#: The width plain output is laid out in: wide enough that no table or line is ever wrapped.
PLAIN_WIDTH = 100_000
#: The length of a rule (heading line) in plain output.
PLAIN_RULE_WIDTH = 80


def make_console(*, stderr: bool = False, highlight: bool = False) -> Console:
    """A console on stdout (or stderr): rich's on a terminal, plain and unwrapped otherwise."""
    from rich.console import Console  # heavy: imported only by the commands that print with rich
    from rich.rule import Rule  # heavy: rich

    class _PlainConsole(Console):
        def rule(
            self, title: Any = "", *, characters: str = "─", style: Any = "rule.line", align: Any = "center"
        ) -> None:
            self.print(
                Rule(title=title, characters=characters, style=style, align=align), width=PLAIN_RULE_WIDTH
            )

    stream = sys.stderr if stderr else sys.stdout
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        return Console(stderr=stderr, highlight=highlight)
    return _PlainConsole(
        stderr=stderr,
        highlight=False,
        soft_wrap=True,
        width=PLAIN_WIDTH,
        color_system=None,
        force_terminal=False,
        force_interactive=False,
    )
