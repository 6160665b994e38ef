"""Exceptions raised by ehservo.

Every error a user can cause by bad input derives from :class:`EhservoError`; the CLI
turns those into a one-line message and exit status 2, so they must carry a message
that names the offending key and its allowed range.
"""

from __future__ import annotations


class EhservoError(Exception):
    """Base class of all errors caused by user input or a failed run."""


class ConfigError(EhservoError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    Parameters
    ----------
    key:
        Dotted name of the offending entry, e.g. ``"controller.K"``; empty when the
        problem is the file as a whole (e.g. malformed TOML).
    message:
        What is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)


class SimulationError(EhservoError):
    """A simulation could not be carried out (e.g. it diverged)."""


class ConfigWarning(UserWarning):
    """An input that is valid but probably not what the user meant (e.g. a key of a law not in use).

    The CLI prints it as one line ``ehservo: warning: <key>: <what>`` on stderr; a command's
    ``--strict`` turns it into a :class:`ConfigError`.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)
