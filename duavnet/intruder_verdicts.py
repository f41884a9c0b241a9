"""Verdicts of the several-intruders study that the generic report does not give.

The generic study report (``duavnet report``) tests each sweep's trend and
compares each decentralised sweep with its centralised one value by value. The
question of the study, "does the decentralised assignment do as well as the
centralised baseline?", needs the runs pooled over intruder counts, and the
assignment quality (``assign_coverage``) beside success. :func:`verdicts`
decides from the numbers (pure); :func:`study_rows` and :func:`write_verdicts`
only read a results directory and write ``verdicts.md`` next to the report::

    python -m duavnet.intruder_verdicts results/intruders reports/intruders/verdicts.md
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pandas as pd

#: Two-sided Fisher p below which success rates are called different.
ALPHA = 0.05


def study_rows(results: str | Path) -> pd.DataFrame:
    """One row per completed run: size, loss, intruder count, assignment and the outcome.

    Args:
        results: A results directory of the ``intruders`` study.

    Returns:
        Columns ``n_duavs, loss, count, assignment, success, mission_time,
        assign_coverage, assign_doubled, assign_messages, end_time``.
    """
    from duavnet.study.storage import load_results, read_manifest

    df = load_results(results)
    df = df[df["status"] == "ok"].copy()
    overrides = {p["id"]: dict(p["overrides"]) for p in read_manifest(results)["study"]["points"]}
    ov = df["point"].map(overrides)
    df["loss"] = [float(o.get("channel.loss_p", 0.0)) for o in ov]
    df["count"] = [int(o.get("muav.count", 1)) for o in ov]
    df["assignment"] = [str(o.get("mission.assignment", "decentralised")) for o in ov]
    for c in ("assign_coverage", "assign_doubled", "assign_messages"):
        if c not in df:
            df[c] = math.nan
    return df[["n_duavs", "loss", "count", "assignment", "success", "mission_time",
               "assign_coverage", "assign_doubled", "assign_messages", "end_time"]]


def _fisher(k1: int, n1: int, k2: int, n2: int) -> float:
    from scipy import stats

    return float(stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue)


def _cmp(dec: pd.DataFrame, cen: pd.DataFrame, where: str) -> str:
    """One sentence: decentralised against centralised success on the rows given."""
    k1, n1 = int(dec["success"].sum()), len(dec)
    k2, n2 = int(cen["success"].sum()), len(cen)
    if not n1 or not n2:
        return f"{where}: no runs to compare."
    p = _fisher(k1, n1, k2, n2)
    if p < ALPHA:
        word = "more" if k1 / n1 > k2 / n2 else "less"
        verdict = f"the decentralised assignment is significantly {word} successful"
    else:
        verdict = "no significant difference in success"
    cov1, cov2 = dec["assign_coverage"].mean(), cen["assign_coverage"].mean()
    return (f"{where}: success decentralised {k1}/{n1} vs centralised {k2}/{n2} (Fisher p = "
            f"{p:.3f}): {verdict}; every intruder covered in {100 * cov1:.0f} % vs "
            f"{100 * cov2:.0f} % of the steps with enough clusters.")


def verdicts(rows: pd.DataFrame) -> list[str]:
    """The generated sentences (see the module docstring).

    Rules: decentralised and centralised are compared on the runs with two or
    more intruders (one intruder needs no assignment), per swarm size and loss
    and pooled; a difference is significant at two-sided Fisher p < :data:`ALPHA`.
    The count trend compares the success with one intruder and with the most.

    Args:
        rows: :func:`study_rows`.

    Returns:
        Sentences, the pooled comparison first.
    """
    out: list[str] = []
    multi = rows[rows["count"] > 1]
    dec = multi[multi["assignment"] == "decentralised"]
    cen = multi[multi["assignment"] == "centralised"]
    out.append(_cmp(dec, cen, "All sizes and losses, 2 or more intruders"))
    for (n, loss), g in multi.groupby(["n_duavs", "loss"], sort=True):
        out.append(_cmp(g[g["assignment"] == "decentralised"], g[g["assignment"] == "centralised"],
                        f"{n} dUAVs, loss {loss:g}"))
    top = int(rows["count"].max())
    one, most = rows[rows["count"] == 1], rows[rows["count"] == top]
    if len(one) and len(most) and top > 1:
        k1, n1, k2, n2 = (int(one["success"].sum()), len(one), int(most["success"].sum()),
                          len(most))
        p = _fisher(k1, n1, k2, n2)
        trend = ("falls significantly" if p < ALPHA and k2 / n2 < k1 / n1 else
                 "rises significantly" if p < ALPHA else "does not change significantly")
        out.append(f"Intruder count, every size, loss and assignment: success with 1 intruder "
                   f"{k1}/{n1}, with {top} intruders {k2}/{n2} (Fisher p = {p:.3f}): success "
                   f"{trend} with the number of intruders.")
    if len(dec):
        per = dec["assign_messages"] / (dec["n_duavs"] * dec["end_time"])
        out.append(f"Cost of the decentralised assignment: {per.mean():.3f} CLAIM/CLAIM_FWD "
                   f"transmissions per dUAV and tick (mean over {len(dec)} runs); the "
                   "centralised baseline sends none (it is out of band).")
    return out


def write_verdicts(results: str | Path, out: str | Path) -> Path:
    """Write :func:`verdicts` of a results directory as a short Markdown file."""
    rows = study_rows(results)
    text = ["# Several intruders: assignment verdicts", "",
            f"Generated from {len(rows)} completed runs of {results} by "
            "duavnet.intruder_verdicts (rules in its docstring).", ""]
    text += [f"- {s}" for s in verdicts(rows)]
    path = Path(out)
    path.write_text("\n".join(text) + "\n", encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m duavnet.intruder_verdicts RESULTS OUT.md``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m duavnet.intruder_verdicts RESULTS_DIR OUT.md", file=sys.stderr)
        return 2
    print(write_verdicts(args[0], args[1]))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())



