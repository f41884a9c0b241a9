"""The replay as a person sees it: a scale on the box and a readable, escaped event log.

Checked on a headless-Chromium screenshot: every scale value the page says it
drew has text pixels at its place in the picture, and the event log shows
words, not JSON, with markup in event details shown as text.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from replay_fixtures import ZONE, chromium_available, chromium_driver, write_scenario_trace

from duavnet.replay import write_replay

SKIP = chromium_available()
HOSTILE = "<img src=x onerror=window.pwned=1>"
EVENTS = [
    (10.0, "ch_elected", 0, {}),
    (60.0, "phase_change", 0, {"phase": "chase", "from": "cluster"}),
    (70.0, "killed", 7, {"node": 7}),
    (120.0, "merge", 4, {"winner": 0, "branches": {"1": 3, "2": 2}}),
    (150.0, "merge", 5, {"winner": 0, "branches": {}}),
    (200.0, "note", 3, {"text": HOSTILE}),
    (240.5, "leave", 2, {"reason": "parent lost", "w_b": 2, "ch": 0}),
]


def _text_pixels(img: np.ndarray, x: float, y: float, half: int = 9) -> int:
    """Dark (text-coloured) pixels in a box around (x, y) of an RGB screenshot."""
    h, w, _ = img.shape
    x0, x1 = max(int(x) - half, 0), min(int(x) + half, w)
    y0, y1 = max(int(y) - half, 0), min(int(y) + half, h)
    box = img[y0:y1, x0:x1, :3].astype(int)
    return int((box.sum(axis=2) < 3 * 120).sum())


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    if SKIP:
        pytest.skip(f"headless Chromium unavailable: {SKIP}")
    d = tmp_path_factory.mktemp("view")
    trace = write_scenario_trace(d / "run.parquet", events=False)
    pq.write_table(pa.table({
        "t": pa.array([e[0] for e in EVENTS], pa.float64()),
        "kind": pa.array([e[1] for e in EVENTS], pa.string()),
        "node": pa.array([e[2] for e in EVENTS], pa.int32()),
        "detail": pa.array([json.dumps(e[3]) for e in EVENTS], pa.string()),
    }), d / "run.events.parquet")
    html = write_replay(trace, d / "replay.html")
    driver = chromium_driver(d / "profile")
    try:
        driver.set_page_load_timeout(60)
        driver.get(html.resolve().as_uri())
        assert driver.execute_script("return typeof window.duavnetReplay") == "object"
        driver.execute_script("window.duavnetReplay.seekTick(250)")
        labels = driver.execute_script("return window.duavnetReplay.scaleLabels()")
        log = driver.execute_script("return document.getElementById('events').textContent")
        log_children = driver.execute_script(
            "return document.querySelectorAll('#events *').length")
        pwned = driver.execute_script("return window.pwned === undefined")
        rect = driver.execute_script(
            "const r = document.getElementById('events').getBoundingClientRect();"
            "return [r.left, r.top, r.right, r.bottom]")
        dpr = driver.execute_script("return window.devicePixelRatio")
        png = driver.get_screenshot_as_png()
    finally:
        driver.quit()
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    keep = os.environ.get("DUAVNET_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        (Path(keep) / "replay-view.png").write_bytes(png)
        shutil.copy(html, Path(keep) / "replay-view.html")
    return {"labels": labels, "log": log, "log_children": log_children, "pwned": pwned,
            "rect": rect, "dpr": dpr, "img": img}


@pytest.mark.browser
def test_box_has_scale_values_visible_in_the_screenshot(page):
    labels, img, dpr = page["labels"], page["img"], page["dpr"]
    by_axis = {a: [lab["text"] for lab in labels if lab["axis"] == a] for a in "xyz"}
    step = [str(round(ZONE[0] * i / 5)) for i in range(6)]
    assert by_axis == {"x": step, "y": step[1:], "z": step[1:]}
    for lab in labels:  # each value has text pixels where the page says it drew it
        n = _text_pixels(img, lab["x"] * dpr, lab["y"] * dpr)
        assert n >= 4, (lab, n)
    # and a box of the same size in the empty top-middle of the view has none
    assert _text_pixels(img, img.shape[1] / 2, 0.12 * img.shape[0]) == 0
    # the x values lie along one edge, in order, spaced apart
    xs = np.array([[lab["x"], lab["y"]] for lab in labels if lab["axis"] == "x"])
    gaps = np.linalg.norm(np.diff(xs, axis=0), axis=1)
    assert (gaps > 15).all(), gaps


@pytest.mark.browser
def test_event_log_is_words_and_escaped(page):
    log = page["log"].splitlines()
    assert log == [
        # the log shows the last 6 events up to the shown tick
        "t = 60  phase change, dUAV 0: phase chase, from cluster",
        "t = 70  killed, dUAV 7",
        "t = 120  merge, dUAV 4: winner 0, branches (1 3, 2 2)",
        "t = 150  merge, dUAV 5: winner 0, branches none",
        f"t = 200  note, dUAV 3: text {HOSTILE}",
        "t = 240.5  leave, dUAV 2: reason parent lost, w_b 2, ch 0",
    ]
    assert not any(c in page["log"] for c in '{}"')  # no raw JSON
    assert page["log_children"] == 0 and page["pwned"]  # markup stayed text
    left, top, right, bottom = (v * page["dpr"] for v in page["rect"])
    box = page["img"][int(top):int(bottom), int(left):int(right), :3].astype(int)
    assert (box.sum(axis=2) < 3 * 120).sum() > 200  # the log is drawn, as text
