"""Errors meant for the user: the CLI prints them as one line and exits non-zero."""


def first_line(exc: BaseException) -> str:
    """An exception's message cut to its first line (or its type's name when it has none): what a
    one-line error quotes of a library's multi-line message."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


class UserError(Exception):
    """A problem with the user's input (path, bag, parameter); no traceback is shown."""

    exit_code = 2


class BagError(UserError):
    """A bag that is missing, not a rosbag2 bag, truncated or corrupt."""


class ParameterError(UserError):
    """A parameter (file) that does not match a node's declared schema."""
