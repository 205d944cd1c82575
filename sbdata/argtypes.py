"""argparse types and the help formatter the command line shares: each type names the bad value."""

from __future__ import annotations

import argparse

SEED_MAX = 2**32 - 1  # numpy's and d3rlpy's seeds are 32-bit


def number(text: str) -> float:
    """A float as given (NaN and inf included; the simulator names them as errors)."""
    try:
        return float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from exc


def int_in(minimum: int, maximum: int | None = None):
    """A type: a whole number in [minimum, maximum]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from exc
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"{text!r} must be <= {maximum}")
        return value

    return parse


def is_whole(value, minimum: int, maximum: int | None = None) -> bool:
    """Whether `value` is an int (not a bool) in [minimum, maximum]: the configs' check of what `int_in` parses."""
    if isinstance(value, bool) or not isinstance(value, int):
        return False
    return minimum <= value and (maximum is None or value <= maximum)


positive_int = int_in(1)
non_negative_int = int_in(0)
seed = int_in(0, SEED_MAX)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows `(default: ...)` only for options that have a real default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS:
            return action.help or ""
        return super()._get_help_string(action)
