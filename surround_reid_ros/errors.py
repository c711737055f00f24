"""Errors meant for the user: the CLI prints them as one line and exits non-zero."""


class UserError(Exception):
    """A problem with the user's input (path, bag, parameter); no traceback is shown."""

    exit_code = 2


class BagError(UserError):
    """A bag that is missing, not a rosbag2 bag, truncated or corrupt."""


class ParameterError(UserError):
    """A parameter (file) that does not match a node's declared schema."""
