"""Errors that reach a user as one line and a non-zero exit, never as a traceback."""


class ForkpilotError(Exception):
    """A user's mistake (bad file, bad value, missing sensor). The CLI prints ``error: <message>``
    and exits with :attr:`exit_code`."""

    exit_code = 2


class ConfigError(ForkpilotError, ValueError):
    """A configuration file or value is invalid; the message names the key and the allowed range."""


class InputError(ForkpilotError, ValueError):
    """An input file or stream cannot be used (unreadable, empty, wrong format)."""
