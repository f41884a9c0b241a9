"""One declarative validation layer: a field spec per key, and one way to check a table.

A :class:`Spec` says what one key takes: its :class:`Kind` (the type, and how a
raw TOML value converts to it), the :class:`Rule` s its value must meet (a
range, a sign), its choices (a misspelt one gets a "did you mean"), its bound
(how far a run can go, checked after the cross-key checks), its unit and a
one-line doc. A :class:`Table` is the specs of one table (a ``[[faults]]`` entry,
a study's ``[study]`` table); :meth:`Table.validate` checks a raw table against
them. The configuration's sections check their fields with :meth:`Spec.check_value`.

Every error is a :class:`~duavnet.errors.ConfigError` (or its
:class:`~duavnet.errors.UnknownNameError`): ``key: got VALUE, expected WHAT (hint)``.
Two presentations of it cover an absent key (:class:`MissingError`, ``key:
missing, expected WHAT``) and an unknown key (:class:`~duavnet.errors.UnknownKeyError`,
``key: unknown key, got VALUE, expected WHAT (hint)``, the one form of every unknown key).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from duavnet.bounds import INT_MAX
from duavnet.errors import ConfigError, UnknownKeyError, UnknownNameError
from duavnet.registry import suggest

#: How a bound message points to its reasons.
BOUND_HINT = "the bound of what a run can do; see docs/model.md, \"Bounds of the configuration\""


class MissingError(ConfigError):
    """An absent key that has no default: ``key: missing, expected WHAT``."""

    def __init__(self, key: str, expected: str, hint: str = "") -> None:
        super().__init__(key, None, expected, hint)
        msg = f"{key}: missing, expected {expected}" + (f" ({hint})" if hint else "")
        Exception.__init__(self, msg)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def finite(v: Any) -> bool:
    """Whether ``v`` is a number with a finite float value (an int too large for one is not)."""
    try:
        return _is_number(v) and math.isfinite(v)
    except OverflowError:
        return False


@dataclass(frozen=True)
class Kind:
    """The type of a key: what a raw value must be, and what it converts to.

    Attributes:
        expected: What the value must be, as an error message says it (``"a number"``).
        convert: The raw value to the checked one; ``_WRONG`` means it is wrong.
            It may raise :class:`ConfigError` itself for a sharper message.
    """

    expected: str
    convert: Callable[[str, Any], Any]

    def coerce(self, key: str, value: Any) -> Any:
        """``value`` converted, or a ConfigError naming ``key``."""
        out = self.convert(key, value)
        if out is _WRONG:
            raise ConfigError(key, value, self.expected)
        return out


#: What a :attr:`Kind.convert` returns for a wrong value.
_WRONG = object()


@dataclass(frozen=True)
class Rule:
    """A condition on a converted value, and what the message says is expected.

    Attributes:
        ok: Whether a value meets the rule.
        expected: The message's expectation, e.g. ``"a number > 0"``.
    """

    ok: Callable[[Any], bool]
    expected: str


@dataclass(frozen=True)
class Spec:
    """Everything about one key: type, rules, choices, bound, unit and doc.

    Attributes:
        kind: Its type.
        doc: One line on what it sets.
        unit: Its unit (``u``, ``tick``, ...; ``1`` for a pure number, ``name``,
            ``bool`` or ``path`` for the rest).
        rules: Conditions on the value, checked in order.
        choices: The names it takes (a misspelt one gets a "did you mean").
        plugin: The registry its names come from (checked by the registry).
        bound: ``(lo, hi)``: a non-zero value (each coordinate of a point)
            must lie in it; checked by :meth:`check_bound` after the cross-key checks.
        default: The value of an absent key (it is checked like a given one).
        required: If not empty, the key must be given: what an absent one expects.
    """

    kind: Kind
    doc: str = ""
    unit: str = ""
    rules: tuple[Rule, ...] = ()
    choices: tuple[str, ...] = ()
    plugin: str = ""
    bound: tuple[float, float] | None = None
    default: Any = None
    required: str = ""

    def check_value(self, key: str, value: Any) -> None:
        """Check a converted value against the choices and rules (not the bound)."""
        if self.choices and value not in self.choices:
            names = list(self.choices)
            raise UnknownNameError(key, value, f"one of {names}", suggest(str(value), names))
        for rule in self.rules:
            if not rule.ok(value):
                raise ConfigError(key, value, rule.expected)

    def check(self, key: str, value: Any) -> Any:
        """Convert and check a raw value (not the bound); the converted value."""
        out = self.kind.coerce(key, value)
        self.check_value(key, out)
        return out

    @property
    def zero_allowed(self) -> bool:
        """Whether 0 meets every rule (a bound message then offers it: 0 means off)."""
        try:
            return all(rule.ok(0) for rule in self.rules)
        except TypeError:
            return False

    def check_bound(self, key: str, value: Any, offer_zero: bool | None = None) -> None:
        """A non-zero ``value`` (every coordinate of a point) must lie in :attr:`bound`.

        Args:
            key: The key, for the message.
            value: The converted value.
            offer_zero: Whether the message offers 0 (default: :attr:`zero_allowed`).
        """
        if self.bound is None:
            return
        lo, hi = self.bound
        for v in value if isinstance(value, tuple) else (value,):
            if v != 0 and not lo <= v <= hi:
                zero = self.zero_allowed if offer_zero is None else offer_zero
                text = bound_text(lo, hi)
                raise ConfigError(key, value, f"0 or a value in {text}" if lo > 0 and zero
                                  else f"a value in {text}", BOUND_HINT)


def bound_text(lo: float, hi: float) -> str:
    """``[1e-09, 1e+07]`` for real bounds, ``[1, 10000]`` for integer ones."""
    if isinstance(lo, float) or isinstance(hi, float):
        return f"[{lo:g}, {hi:g}]"
    return f"[{lo}, {hi}]"


@dataclass(frozen=True)
class Table:
    """The specs of one table, and how its key names and errors are written.

    Attributes:
        fields: Key name to spec, in the order they are checked.
        sep: Joins the table's place and a key name (``faults[0]`` ``.`` ``at``).
        unknown: What an unknown key expects (``{names}`` is the list of keys).
        study_style: Absent keys as :class:`MissingError` and the known keys
            listed in their order (a study file); else an absent key is a
            ConfigError showing None, as faults do. An unknown key is always an
            :class:`~duavnet.errors.UnknownKeyError`.
        tolerate: An unknown key that is let through with this value (a
            fault's field of another kind at its default, as ``to_dict`` writes it).
        extra: Keys the table has that its caller checks (a fault's ``kind``).
    """

    fields: Mapping[str, Spec]
    sep: str = "."
    unknown: str = "one of {names}"
    study_style: bool = False
    tolerate: Callable[[str, Any], bool] | None = None
    extra: tuple[str, ...] = ()

    def check_keys(self, where: str, table: Mapping[str, Any]) -> None:
        """Every key of ``table`` is one of :attr:`fields` (or :attr:`extra`)."""
        names = [*self.fields, *self.extra]
        for k in table:
            if k in names or self.tolerate is not None and self.tolerate(k, table[k]):
                continue
            shown_names = names if self.study_style else sorted(names)
            expected = self.unknown.format(names=shown_names)
            raise UnknownKeyError(f"{where}{self.sep}{k}", table[k], expected,
                                  suggest(str(k), shown_names))

    def validate(self, where: str, table: Mapping[str, Any]) -> dict[str, Any]:
        """Check a raw table: no unknown key, every key converted and checked.

        Args:
            where: The table's place, the start of every key in a message
                (``faults[0]``, ``study.toml [study]``).
            table: The table as read.

        Returns:
            Key name to converted value, for every spec (an absent key's default).

        Raises:
            ConfigError: An unknown key (with a "did you mean"), a required key
                absent, a value of the wrong type, out of its choices or rules.
        """
        self.check_keys(where, table)
        out: dict[str, Any] = {}
        for name, spec in self.fields.items():
            key = f"{where}{self.sep}{name}"
            if name not in table and spec.required:
                if self.study_style:
                    raise MissingError(key, spec.required)
                raise ConfigError(key, None, spec.required)
            out[name] = spec.check(key, table.get(name, spec.default))
        return out


# ---------------------------------------------------------------------------- kinds
def _bool(_key: str, v: Any) -> Any:
    return v if isinstance(v, bool) else _WRONG


def _int(_key: str, v: Any) -> Any:
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    if isinstance(v, float) and v.is_integer() and abs(v) <= INT_MAX:
        return int(v)
    return _WRONG


def _finite(key: str, v: Any) -> float:
    """``v`` as a finite float, or a ConfigError (``inf``, ``nan``, an int too large)."""
    if not finite(v):
        raise ConfigError(key, v, "a finite number")
    return float(v)


def _float(key: str, v: Any) -> Any:
    return _finite(key, v) if _is_number(v) else _WRONG


def _str(_key: str, v: Any) -> Any:
    return v if isinstance(v, str) else _WRONG


def _numbers(broadcast: int) -> Callable[[str, Any], Any]:
    """A list of finite numbers as a tuple; a single number is ``broadcast`` copies of it."""
    def convert(key: str, v: Any) -> Any:
        if broadcast and _is_number(v):
            return (_finite(key, v),) * broadcast
        if isinstance(v, (list, tuple)) and all(map(_is_number, v)):
            return tuple(_finite(key, x) for x in v)
        return _WRONG
    return convert


def _points(key: str, v: Any) -> Any:
    if isinstance(v, (list, tuple)) and all(
            isinstance(p, (list, tuple)) and all(map(_is_number, p)) for p in v):
        return tuple(tuple(_finite(key, x) for x in p) for p in v)
    return _WRONG


def _finite_only(key: str, v: Any) -> float:
    return _finite(key, v)


def _finite_or_inf(key: str, v: Any) -> float:
    return math.inf if v == math.inf and not isinstance(v, bool) else _finite(key, v)


BOOL = Kind("true or false", _bool)
INT = Kind("an integer", _int)
FLOAT = Kind("a number", _float)
STR = Kind("a string", _str)
#: A list of numbers (a point, ``[]`` or three coordinates).
NUMBERS = Kind("a list of numbers", _numbers(0))
#: Three numbers; a single number means all three (a cube's edges).
NUMBERS3 = Kind("a list of numbers", _numbers(3))
POINTS = Kind("a list of points [[x, y, z], ...]", _points)
#: A finite number of a ``[[faults]]`` table (what it expects of any other value, too).
FINITE = Kind("a finite number", _finite_only)
#: An end time: a finite number or ``inf``.
FINITE_OR_INF = Kind("a finite number", _finite_or_inf)


def vector(n: int, expected: str, element: Kind, shown_as: type = tuple) -> Kind:
    """A list of exactly ``n`` values of ``element`` (each checked under the list's key)."""
    def convert(key: str, v: Any) -> Any:
        if not isinstance(v, (list, tuple)) or len(v) != n:
            return _WRONG
        return shown_as(element.coerce(key, x) for x in v)
    return Kind(expected, convert)


def checked(expected: str, ok: Callable[[Any], bool],
            convert: Callable[[Any], Any] = lambda v: v) -> Kind:
    """A kind whose values are those ``ok`` accepts (converted by ``convert``)."""
    return Kind(expected, lambda _k, v: convert(v) if ok(v) else _WRONG)


def optional(kind: Kind) -> Kind:
    """``kind``, or None (an absent key whose default is worked out later)."""
    return Kind(kind.expected, lambda k, v: None if v is None else kind.convert(k, v))


def integer(expected: str) -> Kind:
    """An integer (not a bool, not a float), saying ``expected`` otherwise."""
    return Kind(expected, lambda _k, v: v if isinstance(v, int) and not isinstance(v, bool)
                else _WRONG)


def any_value(_key: str, v: Any) -> Any:
    """Any value, as given (a study's x values)."""
    return v


ANY = Kind("a value", any_value)


# ---------------------------------------------------------------------------- rules
POSITIVE = Rule(lambda v: math.isfinite(v) and v > 0, "a number > 0")
NON_NEGATIVE = Rule(lambda v: math.isfinite(v) and v >= 0, "a number >= 0")
PROBABILITY = Rule(lambda v: 0.0 <= v <= 1.0, "a probability in [0, 1]")
FRACTION = Rule(lambda v: 0 < v <= 1, "a fraction in (0, 1]")
ANGLE = Rule(lambda v: 0 < v <= math.pi, "an angle in (0, pi]")
POINT_OR_EMPTY = Rule(lambda v: len(v) in (0, 3), "[] or three coordinates [x, y, z]")


def at_least(n: int, expected: str = "") -> Rule:
    """An integer ``>= n``."""
    return Rule(lambda v: v >= n, expected or f"an integer >= {n}")


def describe(spec: Spec) -> str:
    """What a key takes, in words: its type, rules, choices and bound (for a key listing)."""
    parts = [spec.kind.expected, *(r.expected for r in spec.rules)]
    if spec.choices:
        parts.append(f"one of {list(spec.choices)}")
    if spec.plugin:
        parts.append(f"a name registered in {spec.plugin}")
    if spec.bound is not None:
        parts.append(f"bound {bound_text(*spec.bound)}")
    return "; ".join(parts)


__all__ = [
    "ANGLE", "ANY", "BOOL", "BOUND_HINT", "FINITE", "FINITE_OR_INF", "FLOAT", "FRACTION", "INT",
    "NON_NEGATIVE", "NUMBERS", "NUMBERS3", "POINTS", "POINT_OR_EMPTY", "POSITIVE", "PROBABILITY",
    "STR", "Kind", "MissingError", "Rule", "Spec", "Table", "UnknownKeyError", "at_least",
    "bound_text", "checked", "describe", "finite", "integer", "optional", "vector",
]
