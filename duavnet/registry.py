"""Named plugin registries with "did you mean" errors.

Protocols, channel models and mUAV behaviours are registered by name and chosen
by name in the configuration, in the manner of Gymnasium's environment registry.
A registry may name the modules that fill it (``plugins``); it imports them the
first time it is asked, so the core reaches the plugins only through here.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Generic, TypeVar

from duavnet.errors import UnknownNameError

T = TypeVar("T")


def suggest(name: str, choices: list[str] | tuple[str, ...]) -> str:
    """Return a "did you mean" hint for a misspelt ``name``, or ``""``.

    Args:
        name: What the user wrote.
        choices: The valid names.

    Returns:
        ``"did you mean 'x'?"`` for the closest match (compared ignoring
        case), else an empty string.
    """
    # case never decides: KHOPCA finds khopca, and a lower-case match outranks the rest
    by_lower: dict[str, str] = {}
    for c in choices:
        by_lower.setdefault(c.lower(), c)
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=0.6)
    return f"did you mean {by_lower[close[0]]!r}?" if close else ""


def load_object(ref: str) -> Any:
    """The object an entry-point style reference names: ``"package.module:attr"``.

    Args:
        ref: A module name, optionally followed by ``:`` and an attribute of it.

    Returns:
        The module, or its attribute.

    Raises:
        ImportError: The module (or one it imports) cannot be imported.
        AttributeError: The module has no such attribute.
    """
    module, _, attr = ref.partition(":")
    obj = importlib.import_module(module)
    return getattr(obj, attr) if attr else obj


class Registry(Generic[T]):
    """A mapping from names to plugin factories.

    Args:
        kind: Human-readable plugin kind, used in error messages.
        key: The configuration key that selects a plugin of this kind.
        plugins: Modules that register into this registry when imported; they
            are imported at the first lookup (any method but :meth:`register`
            and :meth:`add`). An import error propagates: a broken plugin is
            never a silently missing name.
    """

    def __init__(self, kind: str, key: str, plugins: Sequence[str] = ()) -> None:
        self.kind = kind
        self.key = key
        self._entries: dict[str, T] = {}
        self.plugins = tuple(plugins)
        self._loaded = not self.plugins

    def load(self) -> None:
        """Import the :attr:`plugins` modules (once; again after a failed import)."""
        if not self._loaded:
            for module in self.plugins:
                importlib.import_module(module)
            self._loaded = True

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator registering ``obj`` under ``name``.

        Args:
            name: The name users write in the configuration.

        Returns:
            A decorator that stores the object and returns it unchanged.
        """

        def deco(obj: T) -> T:
            if name in self._entries:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._entries[name] = obj
            return obj

        return deco

    def add(self, name: str, obj: T) -> None:
        """Register ``obj`` under ``name`` (non-decorator form)."""
        self.register(name)(obj)

    def get(self, name: str) -> T:
        """Look up a plugin, raising a helpful error for unknown names.

        Args:
            name: Registered name.

        Returns:
            The registered object.

        Raises:
            UnknownNameError: ``name`` is not registered.
        """
        if not self._loaded:
            self.load()
        try:
            return self._entries[name]
        except KeyError:
            names = sorted(self._entries)
            raise UnknownNameError(
                self.key, name, f"one of {names}", suggest(name, names)
            ) from None

    def remove(self, name: str) -> T:
        """Unregister ``name`` and return its object (a test's or a session's own plugin).

        Raises:
            UnknownNameError: ``name`` is not registered.
        """
        obj = self.get(name)
        del self._entries[name]
        return obj

    def names(self) -> list[str]:
        """Sorted list of registered names."""
        self.load()
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        self.load()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        self.load()
        return len(self._entries)
