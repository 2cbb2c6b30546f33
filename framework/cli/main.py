"""Entry point of the ``hri`` command.

Every sub-command is a module in this package exposing ``register(subparsers)``, which adds
its parser and sets ``func`` (a callable taking the parsed arguments and returning an exit
code). User errors (:class:`~framework.core.errors.HriError`) print as one-line messages with a
non-zero exit; Ctrl-C exits 130, SIGTERM 143 (the services, `hri serve decision` and `hri robot
serve`, stop cleanly and exit 0); an unexpected failure prints a short internal-error line
(``--debug`` shows the traceback).
The ``hri`` console script is :mod:`framework.cli.entry`, which handles stop signals while
this module is imported.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from framework import __version__
from framework.core.errors import HriError, PickledModelRefused
from framework.core.signals import Interrupted, stop_signals_raise

#: Sub-command modules, in the order ``hri --help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "run",
    "validate",
    "schema",
    "actions",
    "replay",
    "timeline",
    "console",
    "generate",
    "rules",
    "explain",
    "train",
    "experiment",
    "reproduce",
    "serve",
    "perceive",
    "compile",
    "convert",
    "robot",
)


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr and exit 2: ``error: MESSAGE (see PROG
    --help)``, no usage block. Sub-command parsers are of this class too (``add_subparsers``
    makes its parsers of the parent's class)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        line = " ".join(message.split())
        print(f"error: {line} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="hri",
        description="adaptive-hri: run, validate and study adaptive human-robot interaction scenarios.",
    )
    parser.add_argument("--version", action="version", version=f"adaptive-hri {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show tracebacks (of internal errors and of failing actions)"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"framework.cli.{name}_cmd")
        except ModuleNotFoundError as exc:
            if exc.name == f"framework.cli.{name}_cmd":
                continue
            raise
        module.register(sub)
    return parser


#: The exit code of a run stopped by Ctrl-C (128 + SIGINT), whenever it comes.
EXIT_INTERRUPTED = 130


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hri ARGV`` and return its exit code. Ctrl-C or SIGTERM at any moment, start-up
    included, prints one line and returns 130 (:data:`EXIT_INTERRUPTED`) or 143; never a
    traceback (:mod:`framework.core.signals`)."""
    try:
        with stop_signals_raise():
            return _main(argv)
    except Interrupted as exc:
        print("interrupted", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose or args.debug else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except HriError as exc:
        text = error_text(exc)
        print(f"error: {text}" if "\n" not in text else text, file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        return 0
    except Exception as exc:  # noqa: BLE001 - last line of defence: no raw tracebacks
        if args.debug:
            raise
        print(
            f"internal error: {type(exc).__name__}: {exc} (run with --debug for details; please report this)",
            file=sys.stderr,
        )
        return 1


def error_text(exc: HriError) -> str:
    """A library error as the command line says it: where the library says how to do something
    in its own terms (``trust=True``), the command line names its command and flags."""
    if isinstance(exc, PickledModelRefused):
        return (
            f"{exc.path}: {exc.what}; {exc.RISK}. If you made this file yourself: hri convert-model "
            f"{exc.path} --out NEW.hrimodel --trust-model (or re-train it with 'hri train'); or load "
            "it as it is with --trust-model"
        )
    return str(exc)


def console() -> None:
    """The ``hri`` command: :func:`main`, then exit with its code.

    A process that loaded libqi (``qi``: a run on a robot, ``hri robot serve``) ends with
    :func:`os._exit` once its output is flushed: libqi's threads can abort the interpreter's own
    teardown ("terminate called without an active exception", measured in 1 exit of 6 of
    ``hri robot serve``) or deadlock it (with a ``qi.Application``), and everything the command
    wrote is closed by then.
    """
    code = main()
    if "qi" in sys.modules:
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
