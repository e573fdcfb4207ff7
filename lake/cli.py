"""The argument parser every ringlake command line uses: a misuse is one line naming what is
allowed, on stderr, with exit code 2 (argparse's own errors print the whole usage first).

It lives in `lake` because every package may import `lake` (which imports nothing of ours), so
`collect`, `lake`, `queries`, `viz` and `ringlake` share it instead of each keeping a copy.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

USAGE_ERROR = 2


class OneLineParser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` whose errors are one line (its subparsers are of its class,
    argparse's default)."""

    def error(self, message: str) -> NoReturn:
        for commands in self._commands():
            if message.startswith("the following arguments are required") and (
                commands.dest in message.split(":", 1)[1].replace(",", " ").split()
            ):
                message = f"a command is needed: one of {', '.join(commands.choices)}"
        self.exit(USAGE_ERROR, f"error: {message} (see {self.prog} --help)\n")

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:  # name the options of the (sub)command the arguments were given to
            parser = self._chosen(parsed)
            parser.error(
                f"unrecognized arguments: {' '.join(extras)}; {parser.prog} takes "
                + (", ".join(parser.options()) or "no options")
            )
        return parsed

    def options(self) -> list[str]:
        """The long form of each option but --help."""
        return [
            max(action.option_strings, key=len)
            for action in self._actions
            if action.option_strings and not isinstance(action, argparse._HelpAction)
        ]

    def _commands(self) -> list[argparse._SubParsersAction]:
        return [a for a in self._actions if isinstance(a, argparse._SubParsersAction)]

    def _chosen(self, parsed: argparse.Namespace) -> OneLineParser:
        """The innermost (sub)parser that `parsed` went through."""
        for commands in self._commands():
            sub = commands.choices.get(getattr(parsed, commands.dest, None))
            if isinstance(sub, OneLineParser):
                return sub._chosen(parsed)
        return self


def usage(description: str, *examples: str) -> dict[str, Any]:
    """The keyword arguments of a (sub)command's parser that make its `--help` say what it does
    (`description`, kept as written) and show `examples` after the options."""
    return {
        "description": description,
        "epilog": "examples:\n" + "\n".join(f"  {e}" for e in examples),
        "formatter_class": argparse.RawDescriptionHelpFormatter,
    }


# --- SIGTERM and Ctrl-C: one line, exit 130 or 143 -----------------------------------------------

INTERRUPTED = {signal.SIGINT: 130, signal.SIGTERM: 143}  # 128 + the signal's number


class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C) or SIGTERM, raised where the main thread is: every `finally` and
    `except BaseException` on the way out runs (temporary files are removed, locks released)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum: int, frame: object) -> None:
    for s in INTERRUPTED:  # once: the clean-up on the way out is not interrupted again
        signal.signal(s, signal.SIG_IGN)
    raise Interrupted(signum)


def interrupt_code(e: KeyboardInterrupt) -> int:
    """The exit code of an interruption: 143 for SIGTERM, 130 for Ctrl-C."""
    return INTERRUPTED[getattr(e, "signum", signal.SIGINT)]


def interruptible(main: Callable[..., int | None]) -> Callable[..., int]:
    """A command line's `main` that SIGTERM and Ctrl-C end with one line on stderr and exit
    code 130 (Ctrl-C) or 143 (SIGTERM), never a traceback."""

    @functools.wraps(main)
    def run(argv: list[str] | None = None) -> int:
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for s in INTERRUPTED:
                if signal.getsignal(s) in (signal.SIG_DFL, signal.default_int_handler):
                    previous[s] = signal.signal(s, _raise_interrupted)
        try:
            return main(argv) or 0
        except KeyboardInterrupt as e:
            name = signal.Signals(getattr(e, "signum", signal.SIGINT)).name
            print(
                f"interrupted ({name}): what was complete is kept and nothing half-written is "
                "left; run the same command again to finish",
                file=sys.stderr,
            )
            return interrupt_code(e)
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)

    return run


@contextlib.contextmanager
def ctrl_c_each_time() -> Iterator[None]:
    """Within: every Ctrl-C raises KeyboardInterrupt (under `interruptible` the first one does,
    and the next are ignored while the command cleans up), for a prompt that Ctrl-C gives back.
    SIGTERM is left as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
