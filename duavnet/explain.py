"""Plain words for the jargon in duavnet's output: configuration keys, message kinds, w_B.

Every key's meaning and unit come from the ``Attributes:`` docstring of its
configuration dataclass (:mod:`duavnet.config`, :class:`duavnet.faults.Fault`),
the one place they are written; ``duavnet config show`` adds them as TOML
comments and ``duavnet config explain KEY`` prints one key (or one section).
"""

from __future__ import annotations

import inspect
import math
import re
from dataclasses import fields
from pathlib import Path
from typing import Any

from duavnet.errors import UnknownNameError
from duavnet.registry import suggest

#: Units as the docstrings write them, in parentheses at the end of a sentence.
UNITS = ("u/tick", "1/tick", "tick", "u", "rad", "dB", "bytes")
UNIT_WORDS = {"u": "u (distance unit)", "tick": "tick (time unit)", "u/tick": "u/tick (speed)",
              "1/tick": "1/tick (frequency)", "rad": "rad (angle)", "dB": "dB", "bytes": "bytes"}

#: What each message kind is for (SPEC 5-8; docs/model.md).
MESSAGES: dict[str, str] = {
    "BEACON": "periodic hello of every dUAV: position, KHOPCA weight w_K, role, cluster, "
              "w_B, accept flag",
    "JOIN_REQ": "a UAV without a cluster asks an accepting neighbour to be its parent",
    "JOIN_ACK": "the parent takes the joiner as its child",
    "JOIN_NACK": "the parent refuses the joiner (it no longer accepts)",
    "CM": "control message up a branch to its CH: the branch's length as the sender sees it",
    "BM_A": "balancing message 'accept' from the CH down a shortest branch: its leaf "
            "accepts a new child",
    "BM_D": "balancing message 'delete' down a branch: the chain below a depth leaves the "
            "cluster (re-balancing, a merge, a lost parent)",
    "LEAVE": "a dUAV tells its parent that it leaves the branch",
    "ARQ_ACK": "hop-by-hop acknowledgement of a control message (protocol.retransmit_interval)",
    "ROTATION": "formation update from the CH down every branch: each member's target on the "
                "formation cap (mission.formation_interval)",
    "CLAIM": "several intruders: a CH announces the intruder its cluster chases and its "
             "distance to it (mission.assign_interval)",
    "CLAIM_FWD": "a CLAIM relayed by a dUAV, mission.assign_hops hops from its CH at most",
}
#: Terms of the summary and the trace.
TERMS: dict[str, str] = {
    "w_B": "a dUAV's position on its branch: the CH 0, the branch root 1, the next 2, ...",
    "w_K": "KHOPCA weight; a parent-less dUAV with the maximum weight is a cluster head",
    "CH": "cluster head: decides its cluster's phase and sends ROTATION",
}


def _attributes(cls: type) -> dict[str, str]:
    """``name -> description`` from the ``Attributes:`` section of a class docstring."""
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    inside, current = False, ""
    for line in doc.splitlines():
        if line.strip() == "Attributes:":
            inside = True
            continue
        if not inside:
            continue
        if line and not line.startswith(" "):  # the next section
            break
        m = re.match(r"^ {4}(\w+): (.*)$", line)
        if m:
            current = m.group(1)
            out[current] = m.group(2).strip()
        elif current and line.strip():
            out[current] += " " + line.strip()
    return {k: " ".join(v.replace("``", "").split()) for k, v in out.items()}


def unit_of(text: str) -> str:
    """The unit a description states in parentheses, e.g. ``"(u/tick)"`` -> ``u/tick``."""
    for m in re.finditer(r"\(([^()]*)\)", text):
        if m.group(1) in UNITS:
            return m.group(1)
    return ""


def key_docs() -> dict[str, tuple[str, str]]:
    """Every configuration key: ``section.name -> (meaning, unit)``, faults as ``faults.NAME``."""
    from duavnet.config import SECTIONS
    from duavnet.faults import Fault

    out: dict[str, tuple[str, str]] = {}
    for section, cls in [*SECTIONS.items(), ("faults", Fault)]:
        attrs = _attributes(cls)
        for f in fields(cls):
            text = attrs.get(f.name, "")
            out[f"{section}.{f.name}"] = (text, unit_of(text))
    return out


def _docs_section(key: str) -> str:
    """The heading of docs/model.md that first names ``key`` (a source checkout only)."""
    path = Path(__file__).resolve().parents[1] / "docs" / "model.md"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return ""
    heading = ""
    section = key.split(".")[0]
    for line in text.splitlines():
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
            if f"`{section}.*`" in line or f"`{key}`" in line:
                return heading
        elif f"`{key}`" in line and heading:
            return heading
    return ""


def explain(key: str) -> str:
    """What ``duavnet config explain KEY`` prints: meaning, unit, default of a key or section.

    Raises:
        UnknownNameError: An unknown key or section, with "did you mean".
    """
    from duavnet.config import SECTIONS, Config

    docs = key_docs()
    if key in SECTIONS or key == "faults":
        keys = [k for k in docs if k.startswith(key + ".")]
        return "\n\n".join(explain(k) for k in keys)
    if key not in docs:
        names = [*docs, *SECTIONS, "faults"]
        raise UnknownNameError("KEY", key, "a configuration key section.name or a section",
                               suggest(key, names))
    text, unit = docs[key]
    section, name = key.split(".", 1)
    lines = [key]
    if section != "faults":
        from duavnet.config_text import toml_value

        default = getattr(getattr(Config(), section), name)
        lines.append(f"  default  {toml_value(default)}")
    else:
        lines.append("  in       [[faults]] tables (see examples/faults.toml)")
    unit_text = UNIT_WORDS.get(unit, unit) if unit else "none (a count, name, flag or ratio)"
    lines.append(f"  unit     {unit_text}")
    lines.append(f"  meaning  {text or '-'}")
    where = _docs_section(key)
    if where:
        lines.append(f"  docs     docs/model.md, section \"{where}\"")
    return "\n".join(lines)


def annotated_toml(toml_text: str) -> str:
    """``config show``'s TOML with each key's unit and meaning as a comment above it.

    The comments change nothing when the text is loaded again.
    """
    import textwrap

    docs = key_docs()
    out: list[str] = []
    section = ""
    for line in toml_text.splitlines():
        m = re.match(r"^\[\[?(\w+)\]\]?$", line)
        if m:
            section = m.group(1)
        k = re.match(r"^(\w+) = ", line)
        if k and f"{section}.{k.group(1)}" in docs:
            text, _ = docs[f"{section}.{k.group(1)}"]  # the unit is in the text
            out.extend(textwrap.wrap(text, 98, initial_indent="# ", subsequent_indent="# ",
                                     break_on_hyphens=False) or ["#"])
        out.append(line)
    return "\n".join(out) + "\n"


def converged_text(rec: dict[str, Any]) -> str:
    """``converged t = 412.0``, or ``converged t = - (never)``; the terms say what it means."""
    v = rec.get("convergence_time")
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "converged t = - (never)"
    return f"converged t = {float(v):.1f}"


def _wrapped(head: str, text: str, width: int = 100) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width=width, initial_indent=f"  {head:10s}  ",
                         subsequent_indent=" " * 16, break_on_hyphens=False)


def glossary_lines(rec: dict[str, Any]) -> list[str]:
    """Lines of the run summary that say what its terms and message kinds mean."""
    entries = []
    if "convergence_time" in rec:
        entries.append(("converged", "the first time from which one cluster held every dUAV "
                                     "that is ever clustered for sim.stable_window ticks; - if "
                                     "that never happened"))
    if "max_branch_len" in rec:
        entries.append(("w_B", TERMS["w_B"]))
    kinds = sorted(k[5:] for k in rec if k.startswith("sent_") and rec[k] and k[5:] in MESSAGES)
    entries.extend((k, MESSAGES[k]) for k in kinds)
    lines: list[str] = []
    for i, (name, text) in enumerate(entries):
        lines.extend(_wrapped("terms" if i == 0 else "", f"{name}: {text}"))
    return lines


def cmd_config_explain(args: Any) -> int:
    """``duavnet config explain KEY``."""
    print(explain(args.key))
    return 0
