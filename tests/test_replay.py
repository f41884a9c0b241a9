"""Replay (HTML) and snapshot (PNG) of run traces; a headless-Chromium browser test."""

from __future__ import annotations

import json
import os
import re
import shutil
import struct
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from replay_fixtures import (
    CONFIG_HASH,
    EXPECTED,
    SEED,
    chromium_available,
    chromium_driver,
    write_long_trace,
    write_scenario_trace,
)

from duavnet.errors import TraceError
from duavnet.replay import (
    ROLE_NAMES,
    decode_payload_array,
    extract_payload,
    load_trace,
    write_replay,
)
from duavnet.snapshot import SETTLE_TICKS, resolve_at, write_snapshot

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    return write_scenario_trace(tmp_path_factory.mktemp("trace") / "run.parquet")


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


# ---------------------------------------------------------------- trace reading

def test_load_trace_builds_dense_frames(scenario):
    d = load_trace(scenario)
    assert d.n_duavs == 8 and d.n_frames == 401
    assert np.array_equal(d.ticks, np.arange(401.0))
    rows = pq.read_table(scenario).to_pandas()
    row = rows[(rows.t == 123.0) & (rows.id == 3)].iloc[0]
    f = 123
    assert d.pos[f, 3].tolist() == pytest.approx([row.x, row.y, row.z])
    assert ROLE_NAMES[d.role[f, 3]] == row.role == "DUAV"
    assert d.parent[f, 3] == row.parent == 1
    assert ROLE_NAMES[d.role[f, 8]] == "MUAV"
    assert ROLE_NAMES[d.role[100, 7]] == "DEAD"
    assert d.config_hash == CONFIG_HASH and d.seed == SEED
    assert d.events is not None and d.events.num_rows == 4005


def test_largest_cluster_and_display_phase(scenario):
    d = load_trace(scenario)
    head, size = d.largest_cluster()
    assert (head[5], size[5]) == (-1, 0)          # no CH yet
    assert (head[12], size[12]) == (0, 1)          # lone CH 0
    assert (head[30], size[30]) == (0, 2)          # 2-2 tie goes to the lower id
    assert (head[55], size[55]) == (0, 4)
    assert (head[65], size[65]) == (0, 7)          # after the merge
    assert (head[120], size[120]) == (0, 6)        # 6 dropped out
    phase = [d.phase_names[c] for c in d.display_phase()[[5, 65, 90, 350]]]
    assert phase == ["cluster", "cluster", "chase", "escort"]


@pytest.mark.parametrize("name", ["clustering", "formation", "chase", "escort"])
def test_resolve_phase_names(scenario, name):
    d = load_trace(scenario)
    f, label = resolve_at(d, name)
    assert label == name
    assert d.ticks[f] == EXPECTED[name]


def test_resolve_aliases_and_ticks(scenario):
    d = load_trace(scenario)
    assert d.ticks[resolve_at(d, "Chasing")[0]] == EXPECTED["chase"]
    assert d.ticks[resolve_at(d, "escorting")[0]] == EXPECTED["escort"]
    assert resolve_at(d, "123") == (123, "tick")
    assert resolve_at(d, " 123.4 ") == (123, "tick")
    assert resolve_at(d, "123.6") == (124, "tick")
    assert resolve_at(d, "400") == (400, "tick")


def test_chase_rule_follows_settle_time(scenario):
    from duavnet.snapshot import chase_frame

    d = load_trace(scenario)
    assert SETTLE_TICKS == 100.0
    # membership last changed at t = 130 (6 rejoined); before that at 110 and 60
    assert d.ticks[chase_frame(d, settle_ticks=20)] == 80.0   # stable since 60
    assert d.ticks[chase_frame(d, settle_ticks=60)] == 190.0  # 110 and 130 reset it
    assert d.ticks[chase_frame(d, settle_ticks=100)] == 230.0
    # unreachable settle time: the chase frame with the longest-stable membership
    assert d.ticks[chase_frame(d, settle_ticks=10_000)] == 299.0


def test_resolve_at_errors(scenario, tmp_path):
    d = load_trace(scenario)
    with pytest.raises(TraceError, match=r"expected a tick number or one of clustering"):
        resolve_at(d, "banana")
    with pytest.raises(TraceError, match=r"did you mean 'chase'"):
        resolve_at(d, "chse")
    with pytest.raises(TraceError, match=r"outside the trace, which spans 0\.\.400"):
        resolve_at(d, "400.5")
    with pytest.raises(TraceError, match=r"outside the trace"):
        resolve_at(d, "-1")
    with pytest.raises(TraceError, match=r"--at nan: expected a finite tick in 0\.\.400"):
        resolve_at(d, "nan")
    short = write_scenario_trace(tmp_path / "short.parquet", t_end=250)
    msg = r"never in phase 'escort' \(phases seen: cluster, chase\)"
    with pytest.raises(TraceError, match=msg):
        write_snapshot(short, "escort", tmp_path / "x.png")
    early = write_scenario_trace(tmp_path / "early.parquet", t_end=8)
    for name, why in [("clustering", "no cluster head ever appears"),
                      ("formation", "no cluster ever holds more than half"),
                      ("chase", "never in phase 'chase'")]:
        with pytest.raises(TraceError, match=why):
            write_snapshot(early, name, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def _retable(src: Path, dst: Path, fn) -> Path:
    t = pq.read_table(src)
    pq.write_table(fn(t), dst)
    return dst


def test_bad_traces_raise_trace_error(scenario, tmp_path):
    cases: list[tuple[Path, str]] = []
    cases.append((tmp_path / "missing.parquet", r"missing\.parquet' does not exist"))
    text = tmp_path / "notes.parquet"
    text.write_text("hello")
    cases.append((text, r"is not a Parquet file"))
    cases.append((tmp_path, r"is not a file"))
    plain = _retable(scenario, tmp_path / "plain.parquet", lambda t: t.replace_schema_metadata({}))
    cases.append((plain, r"not a duavnet trace \(no 'duavnet' metadata\)"))
    meta = json.loads(pq.read_schema(scenario).metadata[b"duavnet"])
    v2 = _retable(scenario, tmp_path / "v2.parquet", lambda t: t.replace_schema_metadata(
        {"duavnet": json.dumps({**meta, "version": 2})}))
    cases.append((v2, r"trace version 2 is not supported"))
    garbled = _retable(scenario, tmp_path / "garbled.parquet",
                       lambda t: t.replace_schema_metadata({"duavnet": "{oops"}))
    cases.append((garbled, r"'duavnet' metadata is not valid JSON"))
    no_role = _retable(scenario, tmp_path / "norole.parquet", lambda t: t.drop_columns(["role"]))
    cases.append((no_role, r"lacks column\(s\) role"))
    bad_type = _retable(scenario, tmp_path / "badtype.parquet", lambda t: t.set_column(
        t.schema.get_field_index("x"), "x", pa.array(["a"] * t.num_rows)))
    cases.append((bad_type, r"column 'x' has type string, expected float"))
    weird = _retable(scenario, tmp_path / "weird.parquet", lambda t: t.set_column(
        t.schema.get_field_index("role"), "role",
        pa.array(["GHOST"] + t.column("role").to_pylist()[1:])))
    cases.append((weird, r"column 'role': unknown value\(s\) \['GHOST'\]"))
    big_id = _retable(scenario, tmp_path / "bigid.parquet", lambda t: t.set_column(
        t.schema.get_field_index("id"), "id",
        pa.array([99] + t.column("id").to_pylist()[1:], pa.int32())))
    cases.append((big_id, r"ids must lie in 0\.\.8"))
    empty = _retable(scenario, tmp_path / "empty.parquet", lambda t: t.slice(0, 0))
    cases.append((empty, r"has no rows"))
    ev = scenario.with_name("run.events.parquet")
    cases.append((ev, r"this is an events file, pass the trace beside it \(run\.parquet\)"))
    for path, msg in cases:
        with pytest.raises(TraceError, match=msg):
            write_replay(path, tmp_path / "out.html")
        with pytest.raises(TraceError, match=msg):
            write_snapshot(path, "chase", tmp_path / "out.png")
    assert not (tmp_path / "out.html").exists() and not (tmp_path / "out.png").exists()


def test_missing_events_file_is_tolerated(tmp_path):
    p = write_scenario_trace(tmp_path / "noev.parquet", events=False)
    assert load_trace(p).events is None
    out = write_replay(p, tmp_path / "r.html")
    assert extract_payload(out.read_text())["events"]["t"] == []


# ---------------------------------------------------------------- HTML replay

def test_replay_is_self_contained_and_round_trips(scenario, tmp_path):
    out = write_replay(scenario, tmp_path / "sub" / "replay.html")
    assert out == tmp_path / "sub" / "replay.html"
    html = out.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>")
    # nothing is fetched from anywhere: no URL schemes, no external src/href
    assert not re.search(r"https?://|//cdn|\bsrc\s*=|@import|url\(", html)
    assert re.findall(r'href="([^"]*)"', html) == ["data:,"]
    assert "window.duavnetReplay" in html and "<canvas" in html
    p = extract_payload(html)
    d = load_trace(scenario)
    assert p["frames"] == p["sourceFrames"] == 401 and p["n"] == 8
    assert p["configHash"] == CONFIG_HASH and p["seed"] == SEED
    ticks = decode_payload_array(p, "ticks")
    assert np.array_equal(ticks, np.arange(401.0))
    q = decode_payload_array(p, "pos").reshape(401, 9, 3).astype(np.float64)
    pos = np.asarray(p["lo"]) + q * np.asarray(p["scale"])
    assert np.abs(pos - d.pos).max() <= max(p["scale"]) * 0.51 + 1e-3
    role = decode_payload_array(p, "role").reshape(401, 9)
    assert [ROLE_NAMES[r] for r in role[65]] == ["CH", "DUAV", "DUAV", "DUAV", "DUAV", "DUAV",
                                                 "DUAV", "UAV", "MUAV"]
    parent = decode_payload_array(p, "parent").reshape(401, 9)
    assert parent[65].tolist() == [-1, 0, 0, 1, 0, 4, 5, -1, -1]
    assert decode_payload_array(p, "head")[30] == 0
    disp = decode_payload_array(p, "dispPhase")
    assert p["phaseNames"][disp[350]] == "escort"
    # rare events kept with their details, the 4000-strong beacon flood only counted
    ev = p["events"]
    assert sorted(ev["kinds"]) == ["ch_elected", "escort_start", "join", "kill", "merge"]
    assert ev["omitted"] == {"beacon": 4000}
    assert ev["t"] == [10.0, 15.0, 60.0, 70.0, 300.0]
    assert ev["d"][3] == '{"fault": "kill"}'


def test_long_replay_is_decimated_and_small(tmp_path):
    path, pos = write_long_trace(tmp_path / "long.parquet", n=20, ticks=20000)
    start = time.perf_counter()
    out = write_replay(path, tmp_path / "long.html")
    elapsed = time.perf_counter() - start
    size = out.stat().st_size
    assert size < 15e6
    assert size < 3e6  # 4000 frames x 21 UAVs x 11 bytes, base64: about 1.2 MB
    p = extract_payload(out.read_text())
    ticks = decode_payload_array(p, "ticks")
    assert p["sourceFrames"] == 20001 and p["frames"] <= 4000
    assert ticks[0] == 0 and ticks[-1] == 20000 and np.all(np.diff(ticks) > 0)
    q = decode_payload_array(p, "pos").reshape(p["frames"], 21, 3)
    back = np.asarray(p["lo"]) + q * np.asarray(p["scale"])
    assert np.abs(back - pos[ticks.astype(int)]).max() <= max(p["scale"]) * 0.51 + 1e-3
    assert elapsed < 20


def test_write_replay_reports_unwritable_output(scenario, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(TraceError, match=r"cannot write replay"):
        write_replay(scenario, blocker / "replay.html")


# ---------------------------------------------------------------- PNG snapshots

@pytest.mark.parametrize("at", ["clustering", "formation", "chase", "escort", "42"])
def test_snapshot_writes_png(scenario, tmp_path, at):
    import matplotlib.image as mpimg

    out = write_snapshot(scenario, at, tmp_path / f"snap-{at}.png")
    assert out.stat().st_size > 20_000
    w, h = png_size(out)
    assert (w, h) == (864, 792)  # 7.2 x 6.6 in at 120 dpi
    img = mpimg.imread(out)[..., :3]
    red = (img[..., 0] > 0.8) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)
    black = img.max(axis=2) < 0.12
    assert red.sum() > 50          # the mUAV sphere
    assert black.sum() > 200       # CH markers plus title text


def test_snapshot_draws_on_agg_canvas(scenario):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from duavnet.snapshot import draw_frame

    d = load_trace(scenario)
    fig = draw_frame(d, 250, "chase")
    assert isinstance(fig.canvas, FigureCanvasAgg)
    title = fig.axes[0].get_title()
    assert title == f"Chasing: tick 250, phase chase\nconfig {CONFIG_HASH}, seed {SEED}"


# ---------------------------------------------------------------- browser

BROWSER_SKIP = chromium_available()


def _console_errors(driver) -> list[dict]:
    return [e for e in driver.get_log("browser") if e.get("level") in ("SEVERE", "ERROR")]


@pytest.mark.browser
@pytest.mark.skipif(bool(BROWSER_SKIP), reason=f"headless Chromium unavailable: {BROWSER_SKIP}")
def test_replay_in_headless_chromium(scenario, tmp_path):
    html = write_replay(scenario, tmp_path / "replay.html")
    driver = chromium_driver(tmp_path / "chrome-profile")
    try:
        driver.set_page_load_timeout(30)
        driver.get(html.resolve().as_uri())
        api = driver.execute_script("return typeof window.duavnetReplay")
        assert api == "object", _console_errors(driver)
        assert driver.execute_script("return window.duavnetReplay.frameCount") == 401
        # the 3-D view is drawn: many non-background pixels, the red mUAV among them
        stats = driver.execute_script("return window.duavnetReplay.pixelStats()")
        assert stats["painted"] > 2000, stats
        assert stats["red"] > 30, stats
        # a frame with a CH shows it in black
        driver.execute_script("window.duavnetReplay.seek(250)")
        stats = driver.execute_script("return window.duavnetReplay.pixelStats()")
        assert stats["dark"] > 30, stats
        assert driver.find_element("id", "tick").text == "tick 250"
        assert "tick 250" in driver.title and "chase" in driver.title
        # the canvas is not blank as an image either
        png = driver.execute_script(
            "return document.getElementById('c').toDataURL('image/png').length")
        assert png > 5000
        driver.execute_script("window.duavnetReplay.seek(0)")
        assert driver.execute_script("return window.duavnetReplay.tick()") == 0
        # pressing play advances the tick and the shown tick
        driver.find_element("id", "play").click()
        deadline = time.time() + 10
        while time.time() < deadline:
            if driver.execute_script("return window.duavnetReplay.tick()") >= 3:
                break
            time.sleep(0.1)
        tick = driver.execute_script("return window.duavnetReplay.tick()")
        assert tick >= 3 and driver.execute_script("return window.duavnetReplay.isPlaying()")
        assert driver.find_element("id", "tick").text != "tick 0"
        driver.find_element("id", "play").click()
        assert not driver.execute_script("return window.duavnetReplay.isPlaying()")
        # dragging orbits the camera
        yaw = driver.execute_script("return window.duavnetReplay.camera.yaw")
        from selenium.webdriver.common.action_chains import ActionChains

        view = driver.find_element("id", "view")
        ActionChains(driver).move_to_element(view).click_and_hold().move_by_offset(
            120, 30).release().perform()
        assert driver.execute_script("return window.duavnetReplay.camera.yaw") != yaw
        driver.execute_script("window.duavnetReplay.seek(250)")
        shot = tmp_path / "replay.png"
        driver.save_screenshot(str(shot))
        errors = _console_errors(driver)
        assert errors == [], errors
    finally:
        driver.quit()
    w, h = png_size(shot)
    assert w >= 800 and h >= 500 and shot.stat().st_size > 20_000
    keep = os.environ.get("DUAVNET_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(keep) / "replay-test.png")


# ---------------------------------------------------------------- command line

def test_cli_replay_and_snapshot(scenario, tmp_path, capsys):
    from duavnet.cli import main

    assert main(["replay", str(scenario), "--out", str(tmp_path / "r.html")]) == 0
    assert (tmp_path / "r.html").stat().st_size > 10_000
    assert main(["snapshot", str(scenario), "--at", "formation", "--out",
                 str(tmp_path / "f.png")]) == 0
    assert png_size(tmp_path / "f.png") == (864, 792)
    capsys.readouterr()
    assert main(["snapshot", str(scenario), "--at", "banana", "--out",
                 str(tmp_path / "b.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: --at 'banana': expected a tick number")
    assert "Traceback" not in err
    assert main(["replay", str(tmp_path / "none.parquet"), "--out", str(tmp_path / "n.html")]) == 2
    assert "does not exist" in capsys.readouterr().err


# ---------------------------------------------------------------- real traces

def test_real_trace_from_the_simulator(tmp_path):
    """The reader accepts what duavnet.trace writes, frame for frame."""
    from duavnet import load_config, run

    cfg = load_config(overrides=["sim.max_time=40", "swarm.n_duavs=6"], seed=3)
    trace = tmp_path / "real.parquet"
    run(cfg, trace=trace)
    d = load_trace(trace)
    rows = pq.read_table(trace)
    assert d.n_duavs == 6
    assert d.n_frames * 7 == rows.num_rows
    assert d.ticks[0] == 0.0 and d.ticks[-1] <= 40.0
    assert d.config_hash == cfg.config_hash() and d.seed == 3
    ids = rows.column("id").to_numpy()
    t = rows.column("t").to_numpy()
    last = (t == d.ticks[-1]) & (ids == 6)
    assert d.pos[-1, 6, 0] == rows.column("x").to_numpy()[last][0]
    out = write_replay(trace, tmp_path / "real.html")
    p = extract_payload(out.read_text())
    assert p["frames"] == d.n_frames and p["configHash"] == cfg.config_hash()
    snap = write_snapshot(trace, "20", tmp_path / "real.png")
    assert png_size(snap) == (864, 792)


def test_replay_and_snapshot_replace_only_their_own_files(scenario, tmp_path, capsys):
    """Issue 20 item 5: `replay T --out victim.toml` overwrote any non-Parquet file. Replay and
    snapshot now replace an existing file only if duavnet wrote it (as --trace does)."""
    from duavnet.cli import main

    for cmd, name, extra in (("replay", "victim.toml", []), ("replay", "page.html", []),
                             ("snapshot", "photo.png", ["--at", "chase"])):
        victim = tmp_path / name
        victim.write_bytes(b"x = 1\n" if name.endswith(".toml") else PNG_MAGIC + b"theirs")
        before = victim.read_bytes()
        assert main([cmd, str(scenario), "--out", str(victim), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "duavnet did not write it; refusing to overwrite it" in err[0]
        assert victim.read_bytes() == before
    # their own earlier output is replaced
    page, snap = tmp_path / "r.html", tmp_path / "s.png"
    for _ in range(2):
        assert main(["replay", str(scenario), "--out", str(page)]) == 0
        assert main(["snapshot", str(scenario), "--at", "chase", "--out", str(snap)]) == 0
    assert extract_payload(page.read_text())["configHash"] == CONFIG_HASH
    assert png_size(snap)[0] > 100


HOSTILE = {
    "config_hash": '<img src=x onerror="window.__pwned = 1">',
    "seed": '<b id="injected">7</b>',
    "record": {"success": True, "mission_time": '<img src=y onerror="window.__pwned = 2">'},
}


def hostile_trace(tmp_path: Path) -> Path:
    from replay_fixtures import N, _meta

    meta = {**_meta(N), **HOSTILE}
    return write_scenario_trace(tmp_path / "hostile.parquet", events=False, meta=meta)


def test_replay_page_carries_file_text_only_as_data(tmp_path):
    """Issue 20 item 6: the trace's text reaches the page only inside the JSON data (no "<"
    there, so no "</script>" can end it) and the page's script escapes it before innerHTML."""
    page = write_replay(hostile_trace(tmp_path), tmp_path / "h.html").read_text()
    start = page.index('<script id="duavnet-data" type="application/json">')
    data = page[start:page.index("</script>", start)].split(">", 1)[1]
    assert "<" not in data
    assert extract_payload(page)["configHash"] == HOSTILE["config_hash"]
    assert page.count("onerror") == 2 and "esc(D.configHash)" in page and "esc(D.seed)" in page


@pytest.mark.browser
@pytest.mark.skipif(bool(BROWSER_SKIP), reason=f"headless Chromium unavailable: {BROWSER_SKIP}")
def test_replay_of_a_crafted_trace_runs_no_script_in_chromium(tmp_path):
    """Issue 20 item 6: a trace whose metadata holds HTML (config hash, seed, record values)
    ran script through innerHTML. In Chromium the text now shows literally and runs nothing."""
    html = write_replay(hostile_trace(tmp_path), tmp_path / "hostile.html")
    driver = chromium_driver(tmp_path / "chrome-profile")
    try:
        driver.set_page_load_timeout(30)
        driver.get(html.resolve().as_uri())
        assert driver.execute_script("return typeof window.duavnetReplay") == "object"
        for f in (0, 250, 400):
            driver.execute_script(f"window.duavnetReplay.seek({f})")
            time.sleep(0.2)  # an injected <img> would fire onerror in this time
            assert driver.execute_script("return window.__pwned === undefined")
            assert driver.execute_script(
                "return document.querySelectorAll('#hud img, #hud #injected').length") == 0
            hud = driver.find_element("id", "hud").text
            assert HOSTILE["config_hash"] in hud and HOSTILE["seed"] in hud, hud
        assert HOSTILE["record"]["mission_time"] in hud
        assert _console_errors(driver) == []
    finally:
        driver.quit()


def test_replay_assets_are_package_data_found_by_importlib_resources():
    """The page's HTML/CSS/JS ship as package data: pyproject globs cover every asset file."""
    import fnmatch
    from importlib import resources

    from duavnet.config import tomllib
    from duavnet.replay import ASSET_FILES, ASSETS, DATA_OPEN, page_template

    root = Path(__file__).resolve().parents[1]
    globs = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["duavnet"]
    on_disk = sorted(p.name for p in (root / "duavnet" / ASSETS).iterdir())
    assert on_disk == sorted(ASSET_FILES)
    for name in on_disk:
        assert any(fnmatch.fnmatch(f"{ASSETS}/{name}", g) for g in globs), name
        found = resources.files("duavnet") / ASSETS / name
        assert found.is_file() and found.read_text(encoding="utf-8") == (
            root / "duavnet" / ASSETS / name).read_text(encoding="utf-8")
    page = page_template()
    for slot in ("__TITLE__", "__DATA__", "__JS__"):
        assert page.count(slot) == 1, slot
    assert "__CSS__" not in page and DATA_OPEN + "__DATA__</script>" in page
