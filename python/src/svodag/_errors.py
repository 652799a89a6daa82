"""svodag.Error raised from Python, with the command line's exit code."""

from ._svodag import Error

USAGE, INPUT, FORMAT, IO, LIMIT, INTERNAL = 2, 3, 4, 5, 7, 70


def error(message: str, exit_code: int) -> Error:
    e = Error(message)
    e.exit_code = exit_code
    return e
