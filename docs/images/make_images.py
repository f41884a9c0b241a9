"""Regenerate the README pictures from a real default run.

Usage (from the repository root; needs /usr/bin/chromium and chromedriver)::

    .venv/bin/python docs/images/make_images.py [--seed 1] [--trace /tmp/t.parquet]

Writes ``docs/images/replay.png`` (a browser screenshot of the HTML replay at
the "chase" moment) and ``docs/images/snapshot-{clustering,formation,chase,escort}.png``.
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
