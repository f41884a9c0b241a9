"""Configuration text: files read safely, TOML, ``--set`` values, presets, TOML output.

:func:`read_regular` refuses FIFOs, devices and huge files before reading;
:func:`read_toml` maps every way a configuration file can fail onto one
:class:`~duavnet.errors.ConfigError`; :func:`parse_override` parses one ``--set
key=value``; :func:`to_toml` renders a configuration so that it loads back.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from duavnet.bounds import _Nested
from duavnet.errors import ConfigError

if TYPE_CHECKING:
    from duavnet.config import Config

__all__ = [
    "CONFIG_FILE_MAX", "DEPLOYMENT_FILE_MAX", "PATH_KEYS", "parse_override", "parse_value",
    "read_regular", "read_toml", "to_toml", "toml_value", "tomllib",
]


#: Largest configuration file, and largest deployment file (bytes).
CONFIG_FILE_MAX = 1 << 20
DEPLOYMENT_FILE_MAX = 1 << 24


def read_regular(path: str | Path, cap: int) -> bytes:
    """The content of a regular file of at most ``cap`` bytes.

    The file is opened without blocking and checked before it is read, so a
    FIFO, a device such as ``/dev/zero`` or a huge file is refused at once
    instead of blocking or filling the memory.

    Args:
        path: The file.
        cap: Most bytes accepted.

    Returns:
        The bytes.

    Raises:
        OSError: The file cannot be opened (its ``strerror`` says why), or is a directory.
        ValueError: It is not a regular file, or it is larger than ``cap``
            (the message says which).
    """
    import os
    import stat

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(21, "Is a directory", str(path))
        if not stat.S_ISREG(mode):
            raise ValueError("it is not a regular file (a FIFO, device or socket)")
        chunks: list[bytes] = []
        size = 0
        while size <= cap:
            chunk = os.read(fd, min(1 << 20, cap + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > cap:
            raise ValueError(f"it is larger than {cap // 1024} KiB")
        return b"".join(chunks)
    finally:
        os.close(fd)


def parse_value(text: str) -> Any:
    """Parse a ``--set`` value: a TOML literal if it is one, else a bare string.

    Args:
        text: The text right of ``=``.

    Returns:
        The parsed value (int, float, bool, list or str).
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):  # ValueError: an int of > 4300 digits
        return text
    except RecursionError:
        return _Nested()


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``key=value`` into the key and its parsed value."""
    key, eq, text = item.partition("=")
    if not eq or not key.strip():
        raise ConfigError("--set", item, "key=value, e.g. swarm.n_duavs=30")
    key, text = key.strip(), text.strip()
    if key == "faults":  # a TOML array of inline tables, nothing else makes sense
        try:
            return key, tomllib.loads(f"v = {text}")["v"]
        except (tomllib.TOMLDecodeError, ValueError, RecursionError) as e:
            raise ConfigError("faults", text, 'a TOML array of inline tables, e.g. '
                              '[{kind="kill", at=200.0, node=3}]',
                              str(e) if isinstance(e, tomllib.TOMLDecodeError) else
                              "nested too deep or a number too large") from None
    return key, parse_value(text)


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML table of configuration file ``path``.

    Args:
        path: The ``--config`` file.

    Returns:
        Its nested data (a UTF-8 byte-order mark is allowed).

    Raises:
        ConfigError: For ``--config``: the file cannot be read, is not a regular
            file of at most :data:`CONFIG_FILE_MAX` bytes, not UTF-8 or not valid TOML.
    """
    try:
        text = read_regular(path, CONFIG_FILE_MAX).decode("utf-8-sig")
    except OSError as e:
        raise ConfigError("--config", str(path), "a readable TOML file",
                          e.strerror or "") from None
    except UnicodeDecodeError as e:
        raise ConfigError("--config", str(path), "a UTF-8 encoded TOML file",
                          f"byte {e.object[e.start]:#04x} at offset {e.start} "
                          "is not UTF-8") from None
    except ValueError as e:  # not a regular file, or too large
        raise ConfigError("--config", str(path), "a readable TOML file", str(e)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("--config", str(path), "valid TOML", str(e)) from None
    except (ValueError, RecursionError):  # an int of > 4300 digits; nesting
        raise ConfigError("--config", str(path), "valid TOML of plain values",
                          "a number too large or tables nested too deep") from None


def _with_preset(name: str, data: dict[str, Any]) -> dict[str, Any]:
    """Nested ``data`` laid over the overrides of preset ``name``."""
    from duavnet.presets import preset_overrides

    out: dict[str, Any] = {}
    for key, value in preset_overrides(name):
        section, field_name = key.split(".", 1)
        out.setdefault(section, {})[field_name] = value
    for section, content in data.items():
        if isinstance(content, Mapping) and isinstance(out.get(section), dict):
            out[section] = {**out[section], **content}
        else:
            out[section] = content
    return out


#: Keys whose relative path in a configuration file is relative to that file's folder.
PATH_KEYS = ("swarm.deployment_file",)


def _relative_to_file(data: dict[str, Any], path: Path) -> None:
    """Make the relative :data:`PATH_KEYS` of TOML ``data`` relative to ``path``'s folder."""
    for key in PATH_KEYS:
        section, name = key.split(".")
        table = data.get(section)
        if not isinstance(table, dict):
            continue
        value = table.get(name)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            table[name] = str(path.parent.absolute() / value)


def toml_value(v: Any) -> str:
    """``v`` as a TOML literal (a bool, number, string or list of them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(v)  # pragma: no cover


def to_toml(cfg: Config) -> str:
    """Render the full effective configuration as TOML (round-trips via load)."""
    d = cfg.full_dict()
    out: list[str] = [f"# duavnet configuration, hash {cfg.config_hash()}"]
    for section in (s for s in d if s != "faults"):  # the sections, in their order
        out.append(f"\n[{section}]")
        for k, v in d[section].items():
            out.append(f"{k} = {toml_value(v)}")
    for fault in d["faults"]:
        out.append("\n[[faults]]")
        for k, v in fault.items():
            if v is None or v == [] or v == ():
                continue
            out.append(f"{k} = {toml_value(v)}")
    return "\n".join(out) + "\n"
