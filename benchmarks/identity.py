"""Records and traces of a fixed set of runs, to compare two versions of duavnet bit for bit.

Every speed-up must leave the records and traces byte-identical (issue 17). This
script runs the default mission and the variant configurations below in one
process of whichever duavnet its interpreter imports, and writes every record
(``wall_time_s`` removed: it is the only field that measures the host) and a
digest of a trace to a JSON file; ``--compare`` then lists every difference::

    .venv/bin/python benchmarks/identity.py --out /tmp/new.json
    /tmp/base/.venv/bin/python benchmarks/identity.py --out /tmp/old.json
    .venv/bin/python benchmarks/identity.py --compare /tmp/old.json /tmp/new.json

``--quick`` drops the longer runs (for a check after each step). ``--matrix``
runs instead every configuration of :data:`MATRIX` at each of the seeds 0-4,
each with its trace (``sim.trace_every = 5``): records and trace digests::

    .venv/bin/python benchmarks/identity.py --matrix --out /tmp/new.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FAULTS = (
    'faults=[{kind = "kill", at = 400.0, node = 3}, '
    '{kind = "cut_link", at = 100.0, until = 300.0, nodes = [1, 2]}, '
    '{kind = "jam", at = 200.0, until = 600.0, center = [250.0, 150.0, 250.0], radius = 60.0}]'
)
#: name -> (overrides, seed, in the quick set)
CASES: dict[str, tuple[list[str], int, bool]] = {
    "default-0": ([], 0, True),
    "default-1": ([], 1, True),
    "default-2": ([], 2, False),
    "khopca": (["protocol.name=khopca"], 1, True),
    "bernoulli": (["channel.loss=bernoulli", "channel.loss_p=0.2"], 2, True),
    "gilbert-elliott": (["channel.loss=gilbert_elliott"], 3, True),
    "faults": (["channel.loss=bernoulli", "channel.loss_p=0.1", FAULTS], 1, True),
    "sensed": (["monitor.source=sensed", "monitor.sense_range=220"], 3, True),
    "jitter": (["channel.latency_model=distance", "channel.jitter=uniform",
                "channel.jitter_scale=0.1"], 3, False),
    "n100": (["swarm.n_duavs=100", "zone.size=[855.0, 855.0, 855.0]", "sim.max_time=60"], 0,
             True),
    "n300": (["swarm.n_duavs=300", "zone.size=[1233.0, 1233.0, 1233.0]", "sim.max_time=25"], 0,
             False),
}

#: name -> overrides of the seed matrix (``--matrix``: seeds 0-4 each, records and traces)
MATRIX: dict[str, list[str]] = {
    "default": [],
    "khopca": ["protocol.name=khopca"],
    "bernoulli-0.3": ["channel.loss=bernoulli", "channel.loss_p=0.3"],
    "gilbert-elliott": ["channel.loss=gilbert_elliott"],
    "n40": ["swarm.n_duavs=40"],
    "kill": ['faults=[{kind = "kill", at = 300.0, node = 0}]'],
    "clusterless-chase": ["mission.clusterless_chase=true"],
    "drifter": ["muav.behaviour=drifter"],
}
MATRIX_SEEDS = range(5)


def _clean(rec: dict) -> dict:
    out = {}
    for k, v in rec.items():
        if k == "wall_time_s":
            continue
        if isinstance(v, float) and math.isnan(v):
            v = "nan"
        out[k] = v
    return out


def _trace_digest(path: Path) -> dict:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    h = hashlib.sha256()
    for name in table.column_names:
        h.update(name.encode())
        h.update(repr(table.column(name).to_pylist()).encode())
    meta = table.schema.metadata or {}
    meta = {k.decode(): v.decode() for k, v in meta.items()}
    for k in sorted(meta):
        if "wall" in k:
            continue
        h.update(k.encode())
        h.update(_strip_wall(meta[k]).encode())
    return {"rows": table.num_rows, "columns": table.column_names, "sha256": h.hexdigest()}


def _strip_wall(text: str) -> str:
    try:
        data = json.loads(text)
    except ValueError:
        return text
    if isinstance(data, dict):
        data.pop("wall_time_s", None)
        data.pop("write_id", None)  # a random id of each written file
        rec = data.get("record")
        if isinstance(rec, dict):
            rec.pop("wall_time_s", None)
    return json.dumps(data, sort_keys=True)


def collect(quick: bool) -> dict:
    """Run every case; name -> cleaned record, plus ``trace`` -> digest of a traced run."""
    from duavnet.config import load_config
    from duavnet.simulation import run

    out: dict = {}
    for name, (overrides, seed, in_quick) in CASES.items():
        if quick and not in_quick:
            continue
        out[name] = _clean(run(load_config(overrides=overrides, seed=seed)))
        print(name, "done", file=sys.stderr)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "trace.parquet"
        rec = run(load_config(overrides=["sim.max_time=400", "sim.trace_every=2"], seed=4),
                  trace=path)
        out["trace-record"] = _clean(rec)
        out["trace"] = _trace_digest(path)
    return out


def collect_matrix(names: list[str] | None = None, seeds: list[int] | None = None,
                   out_path: Path | None = None) -> dict:
    """Every :data:`MATRIX` configuration at every seed of :data:`MATRIX_SEEDS`, traced.

    Args:
        names: Only these configurations (default all).
        seeds: Only these seeds (default :data:`MATRIX_SEEDS`).
        out_path: Rewrite this JSON file after every run (a long check keeps what it did).

    Returns:
        ``"NAME-sSEED"`` -> cleaned record, and ``"NAME-sSEED-trace"`` -> trace digest.
    """
    from duavnet.config import load_config
    from duavnet.simulation import run

    out: dict = {}
    with tempfile.TemporaryDirectory() as d:
        for name, overrides in MATRIX.items():
            if names and name not in names:
                continue
            for seed in (MATRIX_SEEDS if seeds is None else seeds):
                path = Path(d) / f"{name}-{seed}.parquet"
                cfg = load_config(overrides=[*overrides, "sim.trace_every=5"], seed=seed)
                out[f"{name}-s{seed}"] = _clean(run(cfg, trace=path))
                out[f"{name}-s{seed}-trace"] = _trace_digest(path)
                print(name, seed, "done", file=sys.stderr)
                if out_path is not None:
                    out_path.write_text(json.dumps(out, sort_keys=True, indent=1))
    return out


def compare(a: dict, b: dict) -> list[str]:
    """Every difference between two collections, one line each."""
    bad = []
    for name in sorted(set(a) & set(b)):
        ra, rb = a[name], b[name]
        for k in sorted(set(ra) | set(rb), key=str):
            if ra.get(k, "<missing>") != rb.get(k, "<missing>"):
                bad.append(f"{name}.{k}: {ra.get(k, '<missing>')!r} != {rb.get(k, '<missing>')!r}")
    return bad


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--matrix", action="store_true",
                   help="the seed matrix (MATRIX x seeds 0-4, traced) instead of CASES")
    p.add_argument("--only", nargs="+", metavar="NAME", help="--matrix: only these configurations")
    p.add_argument("--seeds", nargs="+", type=int, help="--matrix: only these seeds")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"))
    args = p.parse_args(argv)
    if args.compare:
        a, b = (json.loads(x.read_text()) for x in args.compare)
        bad = compare(a, b)
        common = sorted(set(a) & set(b))
        print(f"{len(common)} cases compared: {', '.join(common)}")
        alone = sorted(set(a) ^ set(b))
        if alone:
            print(f"in one file only (not compared): {', '.join(alone)}")
        for line in bad:
            print(line)
        print("IDENTICAL" if not bad else f"{len(bad)} DIFFERENCES")
        return 1 if bad else 0
    data = (collect_matrix(args.only, args.seeds, args.out) if args.matrix
            else collect(args.quick))
    text = json.dumps(data, sort_keys=True, indent=1)
    if args.out:
        args.out.write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
