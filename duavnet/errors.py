"""Exception hierarchy of duavnet.

Every error a user can provoke with bad input derives from :class:`DuavnetError`;
the command line turns it into a one-line message and exit status 2.
"""

from __future__ import annotations

#: Longest value shown in a message (characters of its repr).
SHOWN_MAX = 200


def shown(value: object) -> str:
    """``repr(value)`` for a one-line message: shortened if long, never raising.

    Args:
        value: Any value a user gave.

    Returns:
        Its repr, cut to about :data:`SHOWN_MAX` characters with the full length
        said; a placeholder if it cannot be shown (too deep, or an integer of
        more digits than Python converts).
    """
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        return f"<a {type(value).__name__} too large or too deep to show>"
    if len(text) > SHOWN_MAX:
        text = f"{text[:SHOWN_MAX - 40]}...{text[-10:]} ({len(text)} characters)"
    return text


class DuavnetError(Exception):
    """Base class of every error raised deliberately by duavnet."""


class ConfigError(DuavnetError, ValueError):
    """A configuration key, type or value is invalid.

    Args:
        key: Dotted configuration key, e.g. ``"swarm.n_branches"``.
        value: The offending value as given by the user.
        expected: What would have been accepted.
        hint: Optional extra text, e.g. a "did you mean" suggestion.
    """

    def __init__(self, key: str, value: object, expected: str, hint: str = "") -> None:
        self.key = key
        self.value = value
        self.expected = expected
        self.hint = hint
        msg = f"{key}: got {shown(value)}, expected {expected}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


class UnknownNameError(ConfigError, KeyError):
    """A plugin or key name is not registered; carries a suggestion."""

    def __str__(self) -> str:  # KeyError would repr() the message otherwise
        return Exception.__str__(self)


#: The value of an unknown key that was named without one (``cfg.get("swarm.n_duav")``).
NO_VALUE = object()


class UnknownKeyError(UnknownNameError):
    """A key a table does not have: ``key: unknown key, got VALUE, expected WHAT (hint)``.

    The one form of every unknown key: a configuration key or section (a
    ``--config`` file, ``--set``, a study's ``[base]``), a ``[[faults]]`` field
    and a study table's key. It names the key as written, shows the value it
    was given (left out for a key named without one), says what is accepted
    and, for a misspelt name, suggests the right one.

    Args:
        key: The key as written, with its place (``swarm.n_branchs``,
            ``faults[0].nod``, ``study.toml sweeps[0] labl``).
        value: The value given to it, or :data:`NO_VALUE`.
        expected: What would have been accepted.
        hint: Optional extra text, e.g. a "did you mean" suggestion.
    """

    def __init__(self, key: str, value: object = NO_VALUE, expected: str = "a known key",
                 hint: str = "") -> None:
        super().__init__(key, None if value is NO_VALUE else value, expected, hint)
        got = "" if value is NO_VALUE else f", got {shown(value)}"
        msg = f"{key}: unknown key{got}, expected {expected}" + (f" ({hint})" if hint else "")
        Exception.__init__(self, msg)


class SimulationError(DuavnetError, RuntimeError):
    """The simulation reached an inconsistent state (a bug, not bad input)."""


class StudyError(DuavnetError):
    """A study definition or results directory is invalid."""


class TraceError(DuavnetError):
    """A trace file is missing, unreadable or not a duavnet trace."""
