"""Regenerate the README pictures from a real default run.

Usage (from the repository root; needs /usr/bin/chromium and chromedriver)::

    .venv/bin/python docs/images/make_images.py [--seed 1] [--trace /tmp/t.parquet]

Writes ``docs/images/replay.png`` (a browser screenshot of the HTML replay at
the "chase" moment) and ``docs/images/snapshot-{clustering,formation,chase,escort}.png``,
and rewrites the README's snapshot grid: in time order, each picture captioned
with its tick, the rule that picked it and the main cluster's phase there.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "images"
PHASES = ("clustering", "formation", "chase", "escort")
#: How ``duavnet snapshot --at PHASE`` picks its moment (duavnet.snapshot), for the captions.
RULES = {
    "clustering": "the earliest moment with the most clusters before formation",
    "formation": "the first moment one cluster holds more than half of the living dUAVs",
    "chase": "the first chase moment whose main cluster kept its members for a while",
    "escort": "the middle of the longest escort stretch",
}
BEGIN, END = "<!-- snapshots: written by docs/images/make_images.py -->", "<!-- /snapshots -->"


def snapshot_block(moments: list[tuple[str, float, str]]) -> str:
    """The README's snapshot grid: ``(phase, tick, CH phase)`` in time order, two per row."""
    moments = sorted(moments, key=lambda m: m[1])
    rows = []
    for k in range(0, len(moments), 2):
        pair = moments[k:k + 2]
        rows.append("| " + " | ".join(
            f"**{p}** at t = {t:g}: {RULES[p]} (main CH: {ph})" for p, t, ph in pair) + " |")
        if k == 0:
            rows.append("|" + "---|" * len(pair))
        rows.append("| " + " | ".join(
            f"![{p} at t = {t:g}](docs/images/snapshot-{p}.png)" for p, t, _ in pair) + " |")
    return "\n".join([BEGIN, *rows, END])


def write_readme_block(block: str, readme: Path = ROOT / "README.md") -> None:
    """Replace the snapshot grid between the markers in the README."""
    text = readme.read_text(encoding="utf-8")
    i, j = text.index(BEGIN), text.index(END) + len(END)
    readme.write_text(text[:i] + block + text[j:], encoding="utf-8")


def main() -> int:
    """Run the mission, write the replay and snapshots, take the screenshot."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trace", default="/tmp/t.parquet")
    ap.add_argument("--at", default="chase", help="moment of the replay screenshot")
    args = ap.parse_args()
    duavnet = str(Path(sys.executable).with_name("duavnet"))
    subprocess.run([duavnet, "run", "--seed", str(args.seed), "--trace", args.trace], check=True)

    sys.path.insert(0, str(ROOT / "tests"))
    from replay_fixtures import chromium_driver

    from duavnet.replay import load_trace, write_replay
    from duavnet.snapshot import resolve_at, write_snapshot

    OUT.mkdir(parents=True, exist_ok=True)
    for phase in PHASES:
        print(write_snapshot(args.trace, phase, OUT / f"snapshot-{phase}.png"))
    data = load_trace(args.trace, events=False)
    shown = data.display_phase()
    moments = []
    for phase in PHASES:
        f, _ = resolve_at(data, phase)
        moments.append((phase, float(data.ticks[f]), data.phase_names[shown[f]] or "-"))
    write_readme_block(snapshot_block(moments))
    frame, _ = resolve_at(data, args.at)
    with tempfile.TemporaryDirectory() as tmp:
        html = write_replay(args.trace, Path(tmp) / "replay.html")
        driver = chromium_driver(Path(tmp) / "profile", 1280, 860)
        try:
            driver.get(html.resolve().as_uri())
            driver.execute_script(f"window.duavnetReplay.seekTick({float(data.ticks[frame])})")
            time.sleep(0.3)
            driver.save_screenshot(str(OUT / "replay.png"))
            errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
        finally:
            driver.quit()
    if errors:
        print("browser console errors:", errors, file=sys.stderr)
        return 1
    print(OUT / "replay.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
