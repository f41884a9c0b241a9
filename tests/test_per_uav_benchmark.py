"""benchmarks.per_uav runs (examples are tested by running them) and rejects bad sizes."""

from __future__ import annotations

from benchmarks import per_uav


def test_prints_one_row_per_size_in_order(capsys):
    assert per_uav.main(["--sizes", "20,40", "--start", "2", "--end", "4"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split() for line in lines[2:]]
    assert [r[0] for r in rows] == ["20", "40"]
    assert all(float(r[2]) > 0.0 for r in rows)
    assert rows[0][4] == "1.00"


def test_bad_sizes_are_an_error_that_names_the_option(capsys):
    assert per_uav.main(["--sizes", "20,x"]) == 2
    err = capsys.readouterr().err
    assert "--sizes" in err and "'20,x'" in err
    assert per_uav.main(["--sizes", "20", "--start", "5", "--end", "3"]) == 2
