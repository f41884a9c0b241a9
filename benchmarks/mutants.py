"""Protocol mutation check: every listed mutant must be killed by the tests named for it.

Run ``python -m benchmarks.mutants`` (``--only NAME ...`` for some, ``--list``
to print them). For each mutant the package is copied to a temporary
directory, one source patch (an exact text, which must occur exactly once) is
applied to the copy, and pytest runs the mutant's killing tests in a fresh
interpreter whose imports of ``duavnet`` resolve to the copy. The real files
are never written. A mutant is *killed* when at least one of its tests fails;
the table gives, per mutant, the killing tests and which of them failed. The
exit status is 1 unless every mutant is killed.

Hypothesis runs with a fixed seed (``--hypothesis-seed``) and its example
database in the temporary directory, so the check is reproducible and leaves
no failing example behind in the project.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Import name -> directory of the package in the source tree (pyproject's package-dir).
PACKAGES = {"duavnet": "duavnet", "duavnet.protocols": "protocols",
            "duavnet.channels": "channels", "duavnet.studies": "studies"}

_P = "tests/test_cluster_properties.py::"
_O = "tests/test_khopca_oracle.py::"
_K = "tests/test_khopca.py::"
_C = "tests/test_clustering.py::"
_M = "tests/test_invariant_monitor.py::"
_R = "tests/test_branch_repair.py::"
_MO = "tests/test_message_order.py::"
STORM = _P + "test_invariants_hold_after_loss_jitter_faults_and_motion"
HEAVY = _P + "test_clique_under_heavy_loss_ends_in_one_cluster_with_true_lengths"
ORACLE = _O + "test_simulator_weights_equal_the_oracle_replay"


@dataclass(frozen=True)
class Mutant:
    """One protocol mutant.

    Attributes:
        name: Short name.
        what: What the mutant breaks.
        file: Source file patched (relative to the repository).
        old: Exact text replaced (must occur exactly ``times`` times; every one is replaced).
        new: Replacement.
        tests: pytest node ids that must kill it (at least one must fail).
        times: How often ``old`` occurs: a rule written twice (a fast path and its
            plain reference) is mutated in both.
        also: Further ``(old, new)`` replacements in ``file``, each occurring exactly once
            (the same rule written differently in another path).
    """

    name: str
    what: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    times: int = 1
    also: tuple[tuple[str, str], ...] = ()


B = "protocols/balanced.py"
BJ = "protocols/balanced_join.py"
K = "protocols/khopca.py"

MUTANTS: tuple[Mutant, ...] = (
    Mutant("stale_cm", "a CH accepts an older CM over a newer branch length", B,
           "if t >= self._branch_t.get(s, -math.inf):", "if True:",
           (_MO + "test_ch_keeps_the_length_of_the_newest_cm_whatever_the_arrival_order",
            HEAVY)),
    Mutant("rule4_flipped", "rule 4: the higher id keeps MAX", K,
           "j < own_id for j, v in neighbors.items() if v == max_w",
           "j > own_id for j, v in neighbors.items() if v == max_w",
           (_K + "test_rule4_lower_id_keeps_max", ORACLE),
           also=(("if b.w_k == max_w and j < own_id:", "if b.w_k == max_w and j > own_id:"),)),
    Mutant("rule3_strict", "rule 3 decays only below a strictly lower maximum", K,
           "if top <= w and w != max_w:", "if top < w and w != max_w:",
           (_K + "test_rules_in_order_equal_first_match_exhaustively", ORACLE), times=2),
    Mutant("rule2_off", "rule 2 never elects (an isolated node decays and stays at MIN)", K,
           "if top == min_w and w == min_w:\n        w = max_w",
           "if False:\n        w = max_w",
           (_K + "test_rule2_isolated_node_elects_itself", ORACLE), times=2),
    Mutant("rebalance_bound_plus1", "re-balancing cuts only branches longer than min + 2", B,
           "if length > m + 1:", "if length > m + 2:",
           (_C + "test_killing_mid_branch_breaks_balance_and_rebalancing_restores_it",
            HEAVY, STORM)),
    Mutant("rebalance_skipped", "the CH never re-balances", B,
           "cut = self.do_rebalance and self._rebalance(now)",
           "cut = False and self._rebalance(now)",
           (_C + "test_killing_mid_branch_breaks_balance_and_rebalancing_restores_it",
            HEAVY)),
    Mutant("cm_length_plus1", "an accepting parent reports its branch one too long", B,
           "w_b=self.w_b)\n                self._send_cm(now, self.w_b + 1)",
           "w_b=self.w_b)\n                self._send_cm(now, self.w_b + 2)",
           (_C + "test_static_connected_swarm_converges_to_one_balanced_cluster", STORM)),
    Mutant("no_cm_after_child_lost", "a node that lost its child does not report the new length",
           B, "        self.node.event(\"child_lost\", reason=reason, child=old, w_b=self.w_b)\n"
              "        self._send_cm(now, self.w_b)",
           "        self.node.event(\"child_lost\", reason=reason, child=old, w_b=self.w_b)",
           (HEAVY, STORM)),
    Mutant("wrong_ch_choice", "a UAV one below MAX already takes the CH role", B,
           "elif role == \"UAV\" and w == max_w:",
           "elif role == \"UAV\" and w >= max_w - 1:",
           (ORACLE, STORM)),
    Mutant("baseline_ch_choice", "baseline: a node one below MAX is a CH", K,
           "        if self.w_k == self.max_w:\n            if self.role != \"CH\":",
           "        if self.w_k >= self.max_w - 1:\n            if self.role != \"CH\":",
           (_K + "test_khopca_fixed_point_is_max_minus_hop_distance", ORACLE)),
    Mutant("member_reaches_max", "a member's weight is not held below MAX (SPEC 6 hazard)", B,
           "if role == \"DUAV\" and w >= max_w:",
           "if False and role == \"DUAV\" and w >= max_w:",
           (_K + "test_member_never_reaches_max_nor_takes_the_ch_role",)),
    Mutant("bm_d_keeps_weight", "a node removed by BM_D keeps its weight", B,
           "            self._reset()\n            self.w_k = MIN_WEIGHT\n",
           "            self._reset()\n",
           (_C + "test_bm_d_removes_from_depth_k_and_the_node_above_reports_the_new_length",
            ORACLE)),
    Mutant("leaf_ignores_bma_length", "a leaf opens on any BM_A (a grown branch keeps growing)", B,
           "self.accept = self.w_b <= length", "self.accept = True",
           (HEAVY, STORM, _C + "test_static_connected_swarm_converges_to_one_balanced_cluster")),
    Mutant("join_ack_depth_plus1", "JOIN_ACK gives the child depth parent + 2", B,
           "w_b=self.w_b + 1,\n                          cluster=self.cluster",
           "w_b=self.w_b + 2,\n                          cluster=self.cluster",
           (_C + "test_static_connected_swarm_converges_to_one_balanced_cluster", STORM)),
    Mutant("parent_loss_no_bm_d", "a node that lost its parent does not dissolve its chain", B,
           "        if self.child is not None:\n"
           "            self.arq.send(self.child, \"BM_D\", depth=self.w_b + 1, t=now)\n"
           "        if old is not None:",
           "        if old is not None:",
           ("tests/test_s19_parent_loss.py::"
            "test_a_member_whose_parent_left_n_sends_bm_d_down_its_chain_and_leave_up",
            STORM, HEAVY)),
    Mutant("ch_over_n_b", "a CH accepts one root more than n_B", B,
           "            elif len(self.branches) < self.n_b:\n                ok = True",
           "            elif len(self.branches) <= self.n_b:\n                ok = True",
           (_C + "test_static_connected_swarm_converges_to_one_balanced_cluster", STORM)),
    Mutant("repair_off", "a CH short of n_B branches is never repaired", B,
           "if self.do_repair and not cut:", "if False and not cut:",
           (_R + "test_a_ch_short_of_n_b_branches_gets_them_back",)),
    Mutant("reroot_ignored", "the member asked to move ignores the re-root BM_D", B,
           "float(d[\"t\"]) >= self._link_t):\n            return",
           "float(d[\"t\"]) >= self._link_t) or True:\n            return",
           (_R + "test_a_ch_short_of_n_b_branches_gets_them_back",)),
    Mutant("stale_bma", "a leaf applies an older BM_A over a newer one", B,
           "elif t >= self._bma_t:", "elif True:",
           (_MO + "test_leaf_applies_the_newest_bm_a_whatever_the_arrival_order", HEAVY)),
    Mutant("cm_without_arq", "a node's own CM is sent once, unprotected (lost for good)", B,
           "self.arq.send(self.parent, \"CM\", length=length, t=now, hops=1)",
           "self.node.send(self.parent, \"CM\", length=length, t=now, hops=1)",
           (HEAVY, STORM)),
    Mutant("cm_not_forwarded", "a member does not forward its child's CM to the CH", B,
           "if d[\"hops\"] < self.max_hops and self.parent is not None:", "if False:",
           (_C + "test_static_connected_swarm_converges_to_one_balanced_cluster",)),
    Mutant("baseline_tie_higher_id", "baseline: ties between parents go to the higher id", K,
           "(b.w_k, -b.id) > (best.w_k, -best.id)", "(b.w_k, b.id) > (best.w_k, best.id)",
           (_K + "test_khopca_fixed_point_is_max_minus_hop_distance",)),
    Mutant("refusal_forgotten_at_limit", "a UAV forgets a refusal at the timeout's limit itself",
           BJ, "if not r < limit}", "if r > limit}",
           ("tests/test_s19_refusals.py::"
            "test_forgetting_old_refusals_never_changes_the_join_target",)),
)

_FINDER = r'''
import importlib.machinery, importlib.util, sys
from pathlib import Path
MAP = {MAP!r}
class _Finder:
    @staticmethod
    def find_spec(name, path=None, target=None):
        d = MAP.get(name)
        if d is None:
            return None
        init = Path(d) / "__init__.py"
        return importlib.util.spec_from_file_location(name, init,
                                                      submodule_search_locations=[d])
if MAP:
    sys.meta_path.insert(0, _Finder)
    import duavnet.protocols.balanced as _b
    assert _b.__file__.startswith({TMP!r}), _b.__file__
from hypothesis import Phase, settings
settings.register_profile("mutants", phases=[Phase.explicit, Phase.reuse, Phase.generate])
settings.load_profile("mutants")  # a kill needs one failing example, not its shrinking
import pytest
sys.exit(pytest.main(sys.argv[1:]))
'''


def _copy_tree(dst: Path) -> None:
    for d in PACKAGES.values():
        shutil.copytree(ROOT / d, dst / d, ignore=shutil.ignore_patterns("__pycache__"))


def apply(m: Mutant, tree: Path) -> None:
    """Apply ``m``'s patch to the copy at ``tree`` (raises if a text occurs other than as given)."""
    f = tree / m.file
    src = f.read_text()
    for old, new, times in ((m.old, m.new, m.times), *((o, n, 1) for o, n in m.also)):
        n = src.count(old)
        if n != times:
            raise SystemExit(f"mutant {m.name}: the patched text {old!r} occurs {n} times in "
                             f"{m.file} (expected {times}); update benchmarks/mutants.py")
        src = src.replace(old, new)
    f.write_text(src)


def run_tests(tests: tuple[str, ...], tree: Path | None, timeout: float) -> dict[str, str]:
    """Run ``tests`` against the copy ``tree`` (None: the real sources); node id -> outcome."""
    with tempfile.TemporaryDirectory(prefix="duavnet-mut-run-") as work:
        args = [str(ROOT / t) for t in tests]
        args += ["-q", "-x", "-p", "no:cacheprovider", "--hypothesis-seed=0",
                 f"--rootdir={ROOT}", "-o", "addopts=", "-rA"]
        mapping = {} if tree is None else {k: str(tree / v) for k, v in PACKAGES.items()}
        code = _FINDER.replace("{MAP!r}", repr(mapping)).replace("{TMP!r}", repr(str(tree)))
        cmd = [sys.executable, "-c", code, *args]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        try:
            proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired:
            return dict.fromkeys(tests, "timeout")
        out = proc.stdout + proc.stderr
        return _outcomes(tests, out, proc.returncode)


def _outcomes(tests: tuple[str, ...], out: str, rc: int) -> dict[str, str]:
    """Each test's outcome from pytest's ``-rA`` summary (``-x``: later ones may not run)."""
    lines = out.splitlines()
    res = {}
    for t in tests:
        tail = "/" + t  # pytest prints the node id relative to the working directory
        def seen(word: str, tail: str = tail, t: str = t) -> bool:
            return any(x.startswith(word) and (f"{tail}[" in x or f"{tail} " in x
                                               or x.rstrip().endswith(tail)
                                               or x.startswith(f"{word} {t}")) for x in lines)
        if seen("FAILED") or seen("ERROR"):
            res[t] = "failed"
        elif seen("PASSED"):
            res[t] = "passed"
        else:
            res[t] = "not run"
    if rc not in (0, 1) and "failed" not in res.values():  # collection error, crash
        res[tests[0]] = f"error (pytest exit {rc})"
    return res


def main(argv: list[str] | None = None) -> int:
    """Run the mutation check; exit status 0 iff every selected mutant is killed."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.mutants", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="seconds per mutant before it counts as not killed (default 900)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the check that the killing tests pass on the real sources")
    a = ap.parse_args(argv)
    names = {m.name for m in MUTANTS}
    if a.only:
        bad = [n for n in a.only if n not in names]
        if bad:
            from duavnet.registry import suggest

            hint = suggest(bad[0], sorted(names))
            print(f"--only: unknown mutant {bad[0]!r}; expected one of {sorted(names)}"
                  + (f" (did you mean {hint!r}?)" if hint else ""), file=sys.stderr)
            return 2
    chosen = [m for m in MUTANTS if not a.only or m.name in a.only]
    if a.list:
        for m in chosen:
            print(f"{m.name:26s} {m.file:24s} {m.what}")
        return 0
    if not a.no_baseline and not _baseline_passes(chosen, a.timeout * 2):
        return 1
    rows = []
    for m in chosen:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="duavnet-mut-") as tmp:
            tree = Path(tmp)
            _copy_tree(tree)
            apply(m, tree)
            res = run_tests(m.tests, tree, a.timeout)
        killed = [t for t, o in res.items() if o == "failed" or o.startswith("error")]
        rows.append((m, bool(killed), killed, time.perf_counter() - t0))
        status = "killed" if killed else "SURVIVED"
        print(f"{m.name:26s} {status:8s} {time.perf_counter() - t0:6.0f} s  "
              f"{', '.join(t.split('::')[-1] for t in killed) or '-'}", flush=True)
    return _print_table(rows)


def _baseline_passes(chosen: list[Mutant], timeout: float) -> bool:
    """Whether every killing test of ``chosen`` passes on the real sources (printed)."""
    tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
    t0 = time.perf_counter()
    base = run_tests(tests, None, timeout)
    broken = {t: o for t, o in base.items() if o != "passed"}
    print(f"baseline: {len(tests)} killing tests on the real sources, "
          f"{len(tests) - len(broken)} pass ({time.perf_counter() - t0:.0f} s)")
    if broken:
        for t, o in broken.items():
            print(f"  {o}: {t}")
        print("the killing tests must pass on the real sources first")
    return not broken


def _print_table(rows: list[tuple[Mutant, bool, list[str], float]]) -> int:
    """The results as a Markdown table and the kill rate; 0 iff every mutant was killed."""
    n_killed = sum(1 for r in rows if r[1])
    print()
    print("| mutant | what it breaks | killing tests | killed by | time (s) |")
    print("|---|---|---|---|---|")
    for m, k, killed, dt in rows:
        tests = "<br>".join(t.replace("tests/", "") for t in m.tests)
        by = "<br>".join(t.split("::")[-1] for t in killed) if k else "**SURVIVED**"
        print(f"| {m.name} | {m.what} | {tests} | {by} | {dt:.0f} |")
    print()
    print(f"kill rate: {n_killed}/{len(rows)} = {100.0 * n_killed / max(1, len(rows)):.0f} %")
    return 0 if n_killed == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
