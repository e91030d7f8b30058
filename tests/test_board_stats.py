"""The board's statistics: a bootstrap seed per pair, Holm's correction, no verdict from too few episodes, and the
overall tables (equal task weights, one per score kind, a task set that does not depend on who ran)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import trim_mean

from swarm_env.evaluation import scores


def test_holm_matches_a_hand_computation():
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> raised to 0.06 (step-down)
    assert scores.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert scores.holm([0.3, 0.6]) == pytest.approx([0.6, 0.6])  # 0.3 x 2, then max(0.6, 0.6 x 1)
    assert scores.holm([0.5, 0.9, 0.7]) == pytest.approx([1.0, 1.0, 1.0])  # capped at 1
    assert scores.holm([0.02]) == [0.02] and scores.holm([]) == []
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        scores.holm([1.2])


def _tasks(rng, centre, n, k=3):
    return [list(np.clip(rng.normal(centre, 0.1, n), 0, 1)) for _ in range(k)]


def test_the_pair_seed_comes_from_the_names_alone():
    assert scores.pair_seed("alg2", "midpoint") == scores.pair_seed("midpoint", "alg2")
    assert scores.pair_seed("alg2", "midpoint") != scores.pair_seed("alg2", "oracle")
    # not Python's salted hash(): the same in every process
    code = "from swarm_env.evaluation.scores import pair_seed; print(pair_seed('alg2', 'midpoint'))"
    seen = {subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONHASHSEED": str(h)},
                           capture_output=True, text=True, check=True).stdout.strip() for h in (1, 2)}
    assert seen == {str(scores.pair_seed("alg2", "midpoint"))}
    rng = np.random.default_rng(0)
    a, b = _tasks(rng, 0.6, 8), _tasks(rng, 0.55, 8)
    ab, ba = scores.compare_pair("a", a, "b", b), scores.compare_pair("b", b, "a", a)
    assert ab["p"] == pytest.approx(1 - ba["p"]) and ab["p_value"] == ba["p_value"]
    assert ab["ci95"] == pytest.approx([1 - ba["ci95"][1], 1 - ba["ci95"][0]])


def test_a_third_policy_changes_no_pair_s_bootstrap():
    rng = np.random.default_rng(1)
    a, b, c = _tasks(rng, 0.6, 8), _tasks(rng, 0.57, 8), _tasks(rng, 0.2, 8)
    two = scores.compare_pairs([("a", a), ("b", b)])
    three = scores.compare_pairs([("c", c), ("a", a), ("b", b)])
    ab = next(p for p in three if {p["x"], p["y"]} == {"a", "b"})
    for key in ("p", "ci95", "p_value"):
        assert ab[key] == two[0][key]
    # ... while the correction counts the table's pairs: Holm over the three raw p-values
    assert [p["p_holm"] for p in three] == pytest.approx(scores.holm([p["p_value"] for p in three]))
    assert all(p["family"] == 3 for p in three) and two[0]["family"] == 1


def test_the_p_value_agrees_with_the_ci_on_one_comparison():
    rng = np.random.default_rng(2)
    for shift in (0.0, 0.05, 0.1, 0.3):
        c = scores.compare_pair("x", _tasks(rng, 0.5 + shift, 10), "y", _tasks(rng, 0.5, 10))
        excludes = not c["ci95"][0] <= 0.5 <= c["ci95"][1]
        if abs(c["p_value"] - 0.05) > 0.01:  # away from the boundary, where the two may round differently
            assert excludes == (c["p_value"] < 0.05), c


def test_holm_keeps_false_calls_rare_where_uncorrected_calls_are_not():
    """20 policies with the same score distribution: 190 pairs, all null. Uncorrected, some are called distinct;
    with Holm, none (the family-wise error rate is at most 5 %)."""
    rng = np.random.default_rng(3)
    table = [(f"p{k:02d}", _tasks(rng, 0.5, 8, k=2)) for k in range(20)]
    pairs = scores.compare_pairs(table)
    assert len(pairs) == 190
    assert sum(p["p_value"] < scores.ALPHA for p in pairs) >= 3
    assert not any(p["distinct"] for p in pairs)


def test_no_pair_is_told_apart_from_fewer_than_five_episodes_a_task():
    ones, zeros = [[1.0] * 4, [1.0] * 9], [[0.0] * 4, [0.0] * 9]  # one task with 4 episodes
    (c,) = scores.compare_pairs([("good", ones), ("bad", zeros)])
    assert c["verdict"] == "too few episodes" and not c["distinct"] and c["p_holm"] is None
    assert c["min_episodes"] == 4 and c["family"] == 0
    (c,) = scores.compare_pairs([("good", [[1.0] * 5, [1.0] * 9]), ("bad", [[0.0] * 5, [0.0] * 9])])
    assert c["verdict"] == "distinct" and c["distinct"] and c["p_holm"] < 0.01


def test_equal_weight_iqm_weighs_tasks_not_episodes():
    rng = np.random.default_rng(4)
    even = [list(rng.uniform(0, 1, 8)) for _ in range(3)]
    # equal episode counts divisible by 4: the pooled IQM
    assert scores.equal_weight_iqm_with_ci(even)[0] == pytest.approx(float(trim_mean(np.concatenate(even), 0.25)))
    # repeating every episode of one task three times changes its count, not its weight
    uneven = [even[0] * 3, even[1], even[2]]
    assert scores.equal_weight_iqm_with_ci(uneven)[0] == pytest.approx(scores.equal_weight_iqm_with_ci(even)[0])
    assert scores.iqm_with_ci(uneven)[0] != pytest.approx(scores.iqm_with_ci(even)[0])  # the pooled IQM moves
    point, lo, hi = scores.equal_weight_iqm_with_ci(uneven)
    assert lo <= point <= hi and hi - lo > 0


def test_the_overall_tables_keep_a_fixed_task_set_and_scores_when_another_policy_runs(tmp_path, monkeypatch,
                                                                                       suite_episodes):
    """Adding a policy that does not run every task (Algorithm 1 above PRIVILEGED_MAX_SLOTS) changes neither the
    overall task set nor any other policy's overall IQM or pair; it is listed as missing."""
    from swarm_env.evaluation import board, suites

    suite_episodes("v1", entries=[("precision-test-v1", 2), ("bodies-test-v1", 3), ("resilience-test-v1", 2)])
    monkeypatch.setattr(board, "PRIVILEGED_MAX_SLOTS", 20)  # alg1 then misses resilience's n20 variant
    two = suites.run_leaderboard("v1", tmp_path / "a", policies=["midpoint", "hold"], progress=False)
    three = suites.run_leaderboard("v1", tmp_path / "b", policies=["midpoint", "hold", "alg1"], progress=False)
    assert set(two["overall"]) == {"formation", "resilience"}
    assert two["overall"]["formation"]["tracks"] == ["precision", "bodies"]
    for kind in two["overall"]:
        a, b = two["overall"][kind], three["overall"][kind]
        assert a["tasks"] == b["tasks"]
        assert [(r["policy"], r["iqm"], r["iqm_ci95"]) for r in a["rows"]] == [
            (r["policy"], r["iqm"], r["iqm_ci95"]) for r in b["rows"]]
        assert [(p["x"], p["y"], p["p"], p["ci95"], p["p_value"]) for p in a["pairs"]] == [
            (p["x"], p["y"], p["p"], p["ci95"], p["p_value"]) for p in b["pairs"]]
    assert three["overall"]["resilience"]["missing"] == {"alg1": ["resilience-test-v1/n20-crash0.04-burst3"]}
    assert three["overall"]["formation"]["missing"] == {"alg1": ["precision-test-v1/n30"]}
    assert not three["overall"]["formation"]["privileged_rows"]  # not ranked on fewer tasks
    # two formation tracks with 2 and 4 tasks: the overall IQM weighs each of the 6 tasks the same
    formation = two["overall"]["formation"]
    assert len(formation["tasks"]) == 2 + 4
    kinds = {t[0]: "formation" for t in formation["tasks"]}
    mine = scores.tasks_of([r for r in two["records"] if r["scenario"] in kinds], kinds)["midpoint"]
    expected = scores.equal_weight_iqm_with_ci([mine[tuple(t)] for t in formation["tasks"]])
    assert next(r for r in formation["rows"] if r["policy"] == "midpoint")["iqm"] == pytest.approx(expected[0])
    md = (tmp_path / "b" / "LEADERBOARD.md").read_text()
    assert "Not ranked here, missing tasks: `alg1` (1 of 6: precision-test-v1/n30)" in md
    assert "too few episodes" in md.lower()
    assert "Holm" in md


def test_a_table_whose_pairs_all_have_too_few_episodes_says_so_in_a_few_words():
    from swarm_env.evaluation.track_board import _ties_md

    pairs = (("a", "b"), ("a", "c"), ("b", "c"))
    few = [{"x": x, "y": y, "verdict": "too few episodes", "family": 0} for x, y in pairs]
    assert "every pair" in _ties_md(few) and "a vs b" not in _ties_md(few)
    some = few[:1] + [{"x": "b", "y": "c", "verdict": "distinct", "family": 1, "p": 0.9, "ci95": (0.8, 1.0),
                       "p_holm": 0.001}]
    assert "a vs b" in _ties_md(some) and "every pair" not in _ties_md(some)


def _bootstrap_p(x_tasks, y_tasks, seed):
    """The two-sided bootstrap p-value the boards used before the permutation test (the wrong implementation the
    tests below must tell from the right one)."""
    _, boot = scores._improvement_boot(x_tasks, y_tasks, np.random.default_rng(seed), 2000)
    side = min(int(np.sum(boot <= 0.5)), int(np.sum(boot >= 0.5)))
    return min(1.0, 2.0 * (side + 1) / (len(boot) + 1))


def test_the_pair_test_s_false_call_rate_at_two_tasks_of_five_episodes_is_at_most_five_percent():
    """The exact size of the test under the null hypothesis, for untied scores at 2 tasks x 5 episodes: the
    statistic depends on each task's ranks only, and each of the C(10, 5) = 252 rank arrangements of a task is
    equally likely. Every possible total U (0..50) is run once through ``compare_pair`` and weighted by its exact
    null probability: at most 5 % of null pairs are called. The bootstrap p-value it replaced calls about 9 %."""
    import itertools
    from collections import defaultdict

    by_u: dict[int, tuple[int, ...]] = {}
    count: dict[int, int] = defaultdict(int)
    for chosen in itertools.combinations(range(10), 5):  # X's ranks 0..9 among the pooled ten episodes
        u = sum(chosen) - 10  # Mann-Whitney U of X
        by_u.setdefault(u, chosen)
        count[u] += 1
    total: dict[int, float] = defaultdict(float)
    for u1, u2 in itertools.product(by_u, repeat=2):
        total[u1 + u2] += count[u1] * count[u2] / 252**2

    def task(u):
        x = [float(r) for r in by_u[u]]
        return x, [float(r) for r in range(10) if r not in by_u[u]]

    size = boot_size = 0.0
    for t, prob in total.items():
        (x1, y1), (x2, y2) = task(min(t, 25)), task(t - min(t, 25))
        size += prob * (scores.compare_pair("x", [x1, x2], "y", [y1, y2])["p_value"] < scores.ALPHA)
        boot_size += prob * (_bootstrap_p([x1, x2], [y1, y2], t) < scores.ALPHA)
    assert sum(total.values()) == pytest.approx(1.0)
    assert size <= 0.05 and size == pytest.approx(0.0441, abs=5e-4)  # the discrete statistic's largest tail < 5 %
    assert 0.08 < boot_size < 0.10  # docs/benchmark.md: "about 9 %"


def test_a_seeded_simulation_of_null_pairs_with_ties_calls_at_most_five_percent():
    """300 null pairs at 2 tasks x 5 episodes, scores as on the boards (failures at 0, scores capped at 1, so many
    ties; each task its own distribution, shared by both policies): at most 5 % are called distinct at p < 0.05,
    with the relabellings a board uses (``stats.PERMUTATIONS``)."""
    from swarm_env.evaluation.stats import improvement_permutation_p

    rng = np.random.default_rng(0)
    sims, calls = 300, 0
    for k in range(sims):
        centre, fails = rng.uniform(0.5, 1.0, 2), rng.uniform(0.0, 0.3, 2)

        def draw(c, f):
            return list(np.where(rng.random(5) < f, 0.0, np.clip(rng.normal(c, 0.2, 5), 0.0, 1.0)))

        x, y = [draw(c, f) for c, f in zip(centre, fails)], [draw(c, f) for c, f in zip(centre, fails)]
        calls += improvement_permutation_p(x, y, np.random.default_rng([k, 1])) < scores.ALPHA
    assert calls / sims <= 0.05


def test_the_permutation_p_value_is_exact_on_a_case_counted_by_hand():
    """One task, 2 episodes each, X above Y: of the C(4, 2) = 6 relabellings, 2 are as extreme (P = 1 or 0): p =
    2 / 6 up to the Monte Carlo error; and a real difference at 5 episodes is called."""
    from swarm_env.evaluation.stats import improvement_permutation_p

    p = improvement_permutation_p([[0.9, 0.8]], [[0.1, 0.2]], np.random.default_rng(0), 20_000)
    assert p == pytest.approx(2 / 6, abs=0.01)
    rng = np.random.default_rng(5)
    c = scores.compare_pair("good", _tasks(rng, 0.8, 5, k=2), "bad", _tasks(rng, 0.4, 5, k=2))
    assert c["p_value"] < 0.001 and c["p"] > 0.95
