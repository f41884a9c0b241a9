"""A report document (Markdown and HTML blocks) and its table formatting."""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from duavnet.report.text import _f, _pct, _x

# --------------------------------------------------------------------------- document
#: Markdown syntax anywhere in a line, backslash-escaped: emphasis, code, table cells,
#: strike-through, and the "]" that would close a link or image (``](``, ``][``, ``]:``);
#: a bare ``[62 %, 98 %]`` is no link, as no reference definition can exist (see below).
_MD_INLINE = re.compile(r"([\\`*|~]|\](?=[(\[:]))")
#: ``_`` is emphasis only at a word boundary (CommonMark); inside a word it stays as it is.
_MD_UNDERSCORE = re.compile(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")
#: What starts a block at the beginning of a line: heading, quote, list item, rule, setext.
_MD_LINE_START = re.compile(r"^(\s*)([#>+=\[-]|\d+(?=[.)](?:\s|$)))")


def md_escape(text: str, *, block: bool = True) -> str:
    """Text as Markdown that shows exactly this text: no markup, no HTML, no links.

    ``&``, ``<`` and ``>`` become HTML entities (a Markdown renderer passes
    raw HTML through); Markdown punctuation is backslash-escaped, and so is
    a block marker (or a ``[`` that could start a link reference definition)
    at the start of a line. Words such as ``swarm.n_duavs`` keep their
    ``_``, and an interval such as ``[62 %, 98 %]`` its brackets.

    Args:
        text: Text from a study definition or computed from one.
        block: The text starts lines of a paragraph or list item (False for
            a table cell, a heading or a caption, where no block can start).

    Returns:
        The escaped text.
    """
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    text = _MD_UNDERSCORE.sub(r"\\_", _MD_INLINE.sub(r"\\\1", text))
    if not block:
        return text
    return "\n".join(_MD_LINE_START.sub(_escape_line_start, line) for line in text.split("\n"))


def _escape_line_start(m: re.Match[str]) -> str:
    r"""``# x`` -> ``\# x``; ``1. x`` -> ``1\. x`` (the escape goes before the punctuation)."""
    indent, mark = m.groups()
    return indent + (mark + "\\" if mark[0].isdigit() else "\\" + mark)


@dataclass
class Doc:
    """A report as blocks, rendered to Markdown and to self-contained HTML."""

    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        """A heading."""
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        """A paragraph."""
        self.blocks.append(("p", text))

    def items(self, items: Sequence[str]) -> None:
        """A bullet list."""
        self.blocks.append(("ul", list(items)))

    def table(self, frame: pd.DataFrame) -> None:
        """A table (cells formatted already)."""
        self.blocks.append(("table", frame))

    def figure(self, path: Path, caption: str) -> None:
        """A figure (PNG path relative to the report directory)."""
        self.blocks.append(("fig", (path, caption)))

    def markdown(self) -> str:
        """Render as Markdown (figures by relative path); every text is :func:`md_escape` d."""
        m = md_escape

        def cell(text: str) -> str:
            return md_escape(text, block=False).replace("\n", " ")

        out: list[str] = []
        for kind, v in self.blocks:
            if kind == "h":
                out.append("#" * v[0] + " " + cell(v[1]))
            elif kind == "p":
                out.append(m(v))
            elif kind == "ul":
                out.append("\n".join(f"- {m(i)}".replace("\n", " ") for i in v))
            elif kind == "table":
                cols = [cell(str(c)) for c in v.columns]
                lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
                for row in v.itertuples(index=False):
                    lines.append("| " + " | ".join(cell(str(c)) for c in row) + " |")
                out.append("\n".join(lines))
            elif kind == "fig":
                path, cap = v
                cap = cell(cap)
                out.append(f"![{cap}]({path.as_posix()})\n\n*{cap}*")
        return "\n\n".join(out) + "\n"

    def html(self, root: Path, title: str) -> str:
        """Render as one HTML page with every figure embedded as base64 PNG."""
        e = html.escape
        body: list[str] = []
        for kind, v in self.blocks:
            if kind == "h":
                body.append(f"<h{v[0]}>{e(v[1])}</h{v[0]}>")
            elif kind == "p":
                body.append(f"<p>{e(v)}</p>")
            elif kind == "ul":
                body.append("<ul>" + "".join(f"<li>{e(i)}</li>" for i in v) + "</ul>")
            elif kind == "table":
                head = "".join(f"<th>{e(str(c))}</th>" for c in v.columns)
                rows = "".join("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>"
                               for r in v.itertuples(index=False))
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
            elif kind == "fig":
                path, cap = v
                data = base64.b64encode((root / path).read_bytes()).decode("ascii")
                body.append(f'<figure><img alt="{e(cap)}" src="data:image/png;base64,{data}">'
                            f"<figcaption>{e(cap)}</figcaption></figure>")
        css = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
               "line-height:1.45}table{border-collapse:collapse;margin:1em 0;font-size:0.85em;"
               "display:block;overflow-x:auto;max-width:100%}"
               "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
               "th{background:#eee}img{max-width:100%}figcaption{font-size:0.85em;color:#444}"
               "figure{margin:1em 0}")
        return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{e(title)}</title><style>{css}</style></head><body>\n"
                + "\n".join(body) + "\n</body></html>\n")


def _config_table(cfg: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for section, content in cfg.items():
        if section == "faults":
            for i, f in enumerate(content):
                items = {k: v for k, v in f.items() if v not in (None, [], (), -1, 0.0)
                         or k in ("kind", "at")}
                rows.append({"key": f"faults[{i}]", "value": json.dumps(items)})
            continue
        for k, v in content.items():
            rows.append({"key": f"{section}.{k}", "value": _cell(v)})
    return pd.DataFrame(rows)


def _cell(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    if isinstance(v, float):
        return _x(v)
    return _x(v) if isinstance(v, bool) else str(v)


def _overrides_text(overrides: list[list[Any]]) -> str:
    parts = []
    for k, v in overrides:
        if k == "faults":
            parts.append("faults: " + "; ".join(
                " ".join(f"{a}={_cell(b)}" for a, b in f.items()) for f in v))
        else:
            parts.append(f"{k} = {_cell(v)}")
    return ", ".join(parts) or "(base)"


def _format_table(t: pd.DataFrame, unit: str, has: dict[str, bool]) -> pd.DataFrame:
    out = pd.DataFrame()
    out["x" + (f" ({unit})" if unit else "")] = [_x(x) for x in t["x"]]
    out["runs"] = t["runs"]
    out["errors"] = t["failed_runs"]  # runs that raised; a failed mission is a run too
    out["success"] = [f"{_pct(r)} [{_pct(lo)}, {_pct(hi)}]" for r, lo, hi in
                      zip(t["success_rate"], t["success_lo"], t["success_hi"], strict=True)]
    out["mission time mean (ticks)"] = [_f(v) for v in t["mt_mean"]]
    out["95 % CI"] = [f"[{_f(a)}, {_f(b)}]" for a, b in zip(t["mt_lo"], t["mt_hi"], strict=True)]
    out["median"] = [_f(v) for v in t["mt_median"]]
    out["s.d."] = [_f(v) for v in t["mt_std"]]
    if has.get("clusterless"):
        out["clusterless at end"] = [_f(v, 2) for v in t["clusterless_mean"]]
    if has.get("restore"):
        out["restore time (ticks)"] = [_f(v) for v in t["restore_mean"]]
    if "messages_per_duav" in t:
        out["messages / dUAV"] = [_f(v, 0) for v in t["messages_per_duav"]]
    return out
