"""Where a report goes and what it shows: other reports and files kept, study text literal."""

from __future__ import annotations

import json
import re

from conftest import PNG, synth_results

from duavnet.cli import main
from duavnet.report import write_report
from duavnet.study import MANIFEST, RUNS_DIR

#: One sweep of one point, two runs: a report with one figure.
ONE = {"study": {"name": "one", "runs": 2, "max_time": 50.0, "include_base": False},
       "sweeps": [{"name": "n", "key": "swarm.n_duavs", "values": [10]}]}


def test_default_out_keeps_a_report_of_other_results(tmp_path, monkeypatch, capsys):
    """`duavnet report results/paper` from the repository root replaced the committed
    reports/paper; without --out a report of other results is now kept unless --force."""
    out, _ = synth_results(tmp_path, ONE)
    monkeypatch.chdir(tmp_path)
    committed = tmp_path / "reports" / "one"
    committed.mkdir(parents=True)
    (committed / "report.md").write_text("# Study report: one\n")  # no source line
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duavnet: error: --out: not given") and "--force" in err
    assert (committed / "report.md").read_text() == "# Study report: one\n"
    assert main(["report", str(out), "--force"]) == 0
    assert "(1 figure)" in capsys.readouterr().out
    assert main(["report", str(out)]) == 0  # written from these results: replaced again
    # other results of the same study (another run of it) are not
    man = json.loads((out / MANIFEST).read_text())
    man["created"] = "2030-01-01T00:00:00+0000"
    other = tmp_path / "other"
    other.mkdir()
    (other / MANIFEST).write_text(json.dumps(man))
    (other / RUNS_DIR).symlink_to(out / RUNS_DIR)
    capsys.readouterr()
    assert main(["report", str(other)]) == 2
    assert "holds a report of other results ('res', study 'one'" in capsys.readouterr().err
    # an explicit --out is the user's choice, as the README regenerates the committed reports
    assert main(["report", str(other), "--out", str(committed)]) == 0
    assert '"created": "2030-01-01T00:00:00+0000"' in (committed / "report.md").read_text()


def test_explicit_out_never_replaces_files_duavnet_did_not_write(tmp_path, capsys):
    """Issue 20 item 1: `report R --out V` read V/report.md that duavnet did not write, deleted
    the figures it named, and overwrote report.md and summary.csv. Now exit 2, nothing touched,
    unless --force, which replaces the report files but still removes no figure."""
    from duavnet.report import written_from

    out, _ = synth_results(tmp_path, ONE)
    v = tmp_path / "V"
    (v / "figures").mkdir(parents=True)
    theirs = {"report.md": "![r](figures/important.png)\n", "summary.csv": "a,b\n1,2\n"}
    for name, text in theirs.items():
        (v / name).write_text(text)
    (v / "figures" / "important.png").write_bytes(PNG + b"mine")
    assert main(["report", str(out), "--out", str(v)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("duavnet: error: --out: got ")
    assert "report.md, summary.csv, figures/ not written by duavnet" in err[0]
    assert "--force" in err[0]
    assert {p.name for p in v.rglob("*")} == {"report.md", "summary.csv", "figures",
                                             "important.png"}
    assert all((v / n).read_text() == t for n, t in theirs.items())
    # a folder with only figures, or only a report.html, is refused as well
    for only in ("figures/x.png", "report.html"):
        w = tmp_path / ("W" + only.replace("/", "_"))
        (w / only).parent.mkdir(parents=True, exist_ok=True)
        (w / only).write_bytes(b"x")
        assert main(["report", str(out), "--out", str(w)]) == 2
        assert (w / only).read_bytes() == b"x"
    capsys.readouterr()
    # --force: the report files are replaced, the figure their report named is kept
    assert main(["report", str(out), "--out", str(v), "--force"]) == 0
    assert (v / "figures" / "important.png").read_bytes() == PNG + b"mine"
    assert written_from(v / "report.md") is not None
    # now duavnet's own report: replaced without --force
    assert main(["report", str(out), "--out", str(v)]) == 0
    assert (v / "figures" / "important.png").read_bytes() == PNG + b"mine"


PAYLOADS = ['<img src=x onerror=alert(1)>', "<script>alert(2)</script>",
            "[click](javascript:alert(3))", "![i](http://example.invalid/x.png)",
            "# not a heading", "| not | a cell", "*bold* _em_ `code` ~~s~~", "1. not a list",
            "> not a quote", "a &lt; entity", "$\\frac{a$", "line\n- two"]


def test_report_shows_study_text_literally(tmp_path):
    """Issue 20 item 6 (report.md copied study text unescaped: HTML, links, markup) and item 8
    (a sweep label with "$\\frac{a$" broke matplotlib's mathtext)."""
    import html as html_mod

    from duavnet.report import md_escape

    d = json.loads(json.dumps(ONE))
    d["study"]["description"] = PAYLOADS[0] + " " + PAYLOADS[2]
    d["study"]["note"] = PAYLOADS[11]
    d["sweeps"][0].update(label=PAYLOADS[10] + " " + PAYLOADS[1], unit=PAYLOADS[6],
                          note=PAYLOADS[3] + " " + PAYLOADS[8])
    d["sweeps"].append({"name": "pts", "label": PAYLOADS[4],
                        "points": [{"x": 1, "label": p, "set": {"swarm.n_duavs": 20 + i}}
                                   for i, p in enumerate(PAYLOADS[5:10])]})
    out, _ = synth_results(tmp_path, d)
    paths = write_report(out, tmp_path / "rep")
    md = paths["md"].read_text()
    body = md.split("\n", 1)[1]  # after the source line (an HTML comment duavnet writes)
    assert "<" not in body and ">" not in body.replace("&gt;", "")
    # links and images only for the figures: every other "](", "][", "]:" is escaped
    assert all(m.startswith("](figures/") for m in re.findall(r"(?<!\\)\][(\[:][^)]*", body))
    assert len(re.findall(r"(?<!\\)\]\(", body)) == body.count("](figures/") == paths["figures"]
    assert not re.search(r"^(#+ (?!Study report|Sweep|Default|Fields|Config|Failed|Paper|"
                         r"Resilience)|> |\d+\. )", body, re.M)
    for p in PAYLOADS[:11]:
        assert md_escape(p, block=False).split("\n")[0] in md, p
    page = paths["html"].read_text()
    for p in PAYLOADS:
        if any(c in p for c in "<>&"):
            assert p not in page
    assert html_mod.escape(PAYLOADS[0]) in page and "<script>alert" not in page
    assert paths["figures"] >= 2  # the figure with the mathtext-breaking label was drawn
