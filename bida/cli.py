"""What every command line shares: bad input ends with one line (``error: ...``) and exit 2."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from bida.errors import InputError


def fail(message: str) -> NoReturn:
    """End the command: `message` as one line on stderr, exit status 2."""
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
    raise SystemExit(2)


class Parser(argparse.ArgumentParser):
    """``argparse`` whose errors are one line, without the usage block (``--help`` has it)."""

    def error(self, message: str) -> NoReturn:
        fail(f"{self.prog}: {message}")


def one_line_errors(main: Callable[..., Any]) -> Callable[..., Any]:
    """A CLI's ``main`` whose :class:`~bida.errors.InputError` (a config value, a checkpoint, a
    file) ends the command with one line instead of a traceback."""

    @functools.wraps(main)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return main(*args, **kwargs)
        except InputError as error:
            fail(str(error))

    return run


def count(minimum: int) -> Callable[[str], int]:
    """An ``argparse`` type: an integer of at least `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse
