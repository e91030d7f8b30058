"""The evaluation harness, the scenario suite, statistics, the leaderboard and the swarm-env command."""

import json
import math

import numpy as np
import pytest

from swarm_env.cli import main
from swarm_env.config import EnvConfig
from swarm_env.evaluation import rank_board as lb
from swarm_env.evaluation import scenarios, suites
from swarm_env.evaluation.harness import episode_seed, evaluate, run_episodes, trace_episode
from swarm_env.evaluation.stats import iqm, stratified_iqm_ci, summarize
from swarm_env.records import RECORD_FIELDS

SCHEMA = {
    "policy", "scenario", "variant", "seed", "episode", "n_robots", "body", "theta", "delta", "episode_s",
    "reached_goal", "time_to_goal_s", "settle_time_s", "lower_bound_s", "lower_bound_clock_free_s",
    "time_to_goal_over_lower_bound", "first_event_s", "below_lower_bound", "safe_rate", "safe_rate_after_bound",
    "goal_rate", "min_fault_margin", "failures", "recovery_times_s", "safe_during_recovery", "distance_rad",
    "reversals", "final_max_gap_rad", "final_max_gap_excess_rad", "n_alive_final", "order_violations",
    "transport_success", "transport_time_s", "tipped", "max_load_share", "formed_bound_s", "formed_at_s",
    "safe_rate_ceiling",
}

# Algorithm 2 warns at the paper's Table 1 values (docs/paper.md, slip 4); every other warning shows.
pytestmark = pytest.mark.filterwarnings("ignore::swarm_env.baselines.paper.ThresholdWarning")


def test_records_follow_the_schema_and_are_consistent():
    assert set(RECORD_FIELDS) == SCHEMA  # the declared schema is the one the builder writes
    recs = evaluate("midpoint", "failures", episodes=4, progress=False)
    assert len(recs) == 4
    for r in recs:
        assert set(r) == SCHEMA
        json.dumps(r, allow_nan=False)
        assert 0 <= r["safe_rate"] <= 1 and 0 <= r["goal_rate"] <= 1
        assert r["failures"] == len(r["recovery_times_s"])
        if r["reached_goal"] and r["failures"] == 0:
            # The bound is the fault-free task's (a crash leaves fewer robots, whose goal may be nearer).
            assert r["time_to_goal_s"] >= r["lower_bound_s"] - 1e-9
        assert r["theta"] == pytest.approx(2 * math.pi / 3)
    assert sum(r["failures"] for r in recs) > 0


def test_results_do_not_depend_on_batching_workers_or_episode_count():
    a = evaluate("random", "paper-n5", episodes=6, progress=False)
    b = evaluate("random", "paper-n5", episodes=6, workers=2, progress=False)
    c = evaluate("random", "paper-n5", episodes=3, progress=False)
    assert a == b
    assert a[:3] == c


def test_the_ray_engine_gives_the_same_records():
    ray = pytest.importorskip("ray", reason="the optional ray extra is not installed")

    try:
        a = evaluate("alg2", "paper-n5", episodes=4, progress=False)
        b = evaluate("alg2", "paper-n5", episodes=4, engine="ray", progress=False)
    finally:
        ray.shutdown()
    assert a == b


def test_seeds_differ_per_episode_and_per_base_seed():
    s = {episode_seed(0, i) for i in range(100)} | {episode_seed(1, i) for i in range(100)}
    assert len(s) == 200


def test_overrides_reach_the_config():
    recs = evaluate("hold", "paper-n10", episodes=2, overrides={"n_robots": 7, "episode_s": 2.0}, progress=False)
    assert all(r["n_robots"] == 7 and r["episode_s"] == 2.0 for r in recs)


def test_bad_names_and_overrides_raise_before_running():
    with pytest.raises(ValueError, match="unknown scenario"):
        evaluate("alg2", "paper-n11")
    with pytest.raises(ValueError, match="unknown policy"):
        evaluate("alg22", "paper-n10")
    with pytest.raises(ValueError, match="theta_rad"):
        evaluate("alg2", "paper-n10", overrides={"theta_rad": 5.0})
    with pytest.raises(ValueError, match="episodes"):
        evaluate("alg2", "paper-n10", episodes=0)
    with pytest.raises(ValueError, match="does not exist"):
        evaluate("runs/missing.zip", "paper-n10")


def test_every_scenario_builds_and_the_suites_resolve():
    for s in scenarios.SCENARIOS.values():
        for _, cfg in s.configs():
            assert cfg.episode_s > 0
    assert [s.id for s, _ in suites.suite("quick")] == [s for s, _ in suites.SUITES["quick"].scenarios]
    assert {s.id for s, _ in suites.suite("full")} == {s.id for s in scenarios.SCENARIOS.values() if s.version == 0}
    assert scenarios.get_scenario("paper-n10").id == "paper-n10-v0"
    with pytest.raises(ValueError, match="bump its version"):
        scenarios.register_scenario(scenarios.get_scenario("paper-n10"))


def test_oracle_reaches_the_goal_at_the_bound_tick_when_planning_every_tick():
    cfg = EnvConfig(n_robots=8, synchronous=True, period_ticks=1, episode_s=30.0)
    recs = run_episodes("oracle", cfg, list(range(12)))
    for r in recs:
        assert r["reached_goal"]
        assert r["time_to_goal_s"] == pytest.approx(r["lower_bound_s"], abs=1e-9)
        assert r["lower_bound_clock_free_s"] <= r["lower_bound_s"] + 1e-9


@pytest.mark.parametrize(
    "extra",
    [
        {"robot_radius_m": 0.05},  # asynchronous 5-tick periods: robots start at their first planning tick
        {"max_accel_radps2": 0.2, "period_ticks": 3, "period_max_ticks": 8},  # actuator lag, jittered periods
        {"body": "square"},
    ],
)
def test_oracle_meets_the_clock_aware_bound_with_delays_and_actuator_lag(extra):
    """Median time / clock-aware bound <= 1.05, and most episodes exactly at the bound's tick."""
    cfg = EnvConfig(n_robots=10, episode_s=30.0, **extra)
    recs = run_episodes("oracle", cfg, list(range(24)))
    ratio = np.array([r["time_to_goal_over_lower_bound"] for r in recs])
    assert np.median(ratio) <= 1.05
    assert np.all(ratio >= 1 - 1e-9)
    assert np.mean(np.abs(ratio - 1) < 1e-9) >= 0.5


def test_oracle_never_beats_the_bound_on_polygons_and_replans_after_failures():
    cfg = EnvConfig(n_robots=8, body="square", episode_s=40.0, fault_events=[(15.0, "crash", 2)])
    recs = run_episodes("oracle", cfg, list(range(6)))
    for r in recs:
        assert r["reached_goal"] and r["time_to_goal_s"] >= r["lower_bound_s"] - 1e-9
        assert r["failures"] == 1 and r["recovery_times_s"][0] is not None


def test_iqm_and_its_stratified_ci():
    x = np.arange(1.0, 101.0)
    assert iqm(x) == pytest.approx(np.mean(x[25:75]))
    lo, hi = stratified_iqm_ci([x[:50], x[50:]])
    assert lo < iqm(x) < hi
    assert stratified_iqm_ci([np.full(5, 3.0)]) == (3.0, 3.0)


def test_summary_counts_unreached_episodes_as_the_episode_length():
    recs = evaluate("hold", "paper-n5", episodes=3, progress=False)
    (s,) = summarize(recs)
    assert s["success_rate"] == 0.0 and s["time_to_goal_median_s"] is None
    assert s["time_to_goal_iqm_s"] == pytest.approx(60.0)


def test_leaderboard_writes_files_ranks_and_embeds_in_the_readme(tmp_path, suite_episodes):
    suite_episodes("quick", {"paper-n10-v0": 2, "paper-n20-v0": 2, "failures-v0": 2, "polygons-v0": 1})
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{lb.START}\nold table\n{lb.END}\nafter\n")
    out = tmp_path / "lb"
    res = suites.run_leaderboard("quick", out, policies=["hold", "midpoint", "alg2"], readme=readme, progress=False)
    assert [r["policy"] for r in res["rows"]][-1] == "hold"
    assert res["rows"][0]["success_rate"] >= res["rows"][1]["success_rate"]
    for f in ("LEADERBOARD.md", "leaderboard.json", "time_to_goal_cdf.png", "max_gap_trace.png", "safe_rate.png"):
        assert (out / f).stat().st_size > 0
    assert not list(out.glob(".*.tmp"))
    data = json.loads((out / "leaderboard.json").read_text())
    assert len(data["records"]) == 3 * (2 + 2 + 2 + 5)
    text = readme.read_text()
    assert "old table" not in text and "| 1 |" in text and text.startswith("# x") and text.endswith("after\n")


def test_cli_eval_writes_json_and_bad_arguments_exit_2(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["eval", "--policy", "alg2", "--scenario", "paper-n5", "--episodes", "2", "--json", str(out),
                 "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert len(data["records"]) == 2 and data["summary"][0]["policy"] == "alg2"
    assert "success" in capsys.readouterr().out
    assert main(["eval", "--policy", "nope", "--scenario", "paper-n5"]) == 2
    assert main(["eval", "--policy", "alg2", "--scenario", "nope"]) == 2
    assert main(["eval", "--policy", "alg2", "--scenario", "paper-n5", "--faults", "boom:1"]) == 2
    assert main(["eval", "--policy", "alg2", "--scenario", "paper-n5", "--theta", "9"]) == 2
    assert main(["render", "--policy", "alg2", "--scenario", "paper-n5", "--out", str(tmp_path / "x.avi")]) == 2
    with pytest.raises(SystemExit) as e:
        main(["eval", "--policy", "alg2"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["leaderboard", "--suite", "huge"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert all(len(line) < 300 for line in err.splitlines())


def test_cli_render_lists_and_help(tmp_path, capsys):
    gif = tmp_path / "a.gif"
    assert main(["render", "--policy", "midpoint", "--scenario", "failures", "--out", str(gif), "--seconds", "3"]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 31
    assert main(["render", "--policy", "alg2", "--scenario", "polygons", "--out", str(tmp_path / "f.png"),
                 "--seconds", "1"]) == 0
    assert main(["scenarios"]) == 0 and main(["policies"]) == 0
    out = capsys.readouterr().out
    assert "paper-n39-v0" in out and "oracle" in out
    for cmd in (["--help"], ["eval", "--help"], ["leaderboard", "--help"], ["render", "--help"], ["train", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(cmd)
        assert e.value.code == 0


def test_a_transport_episode_with_a_failure_runs_through_eval_and_render(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert main(["eval", "--policy", "alg2", "--scenario", "transport", "--episodes", "1", "--json", str(out),
                 "--quiet"]) == 0
    (rec,) = json.loads(out.read_text())["records"]
    assert set(rec) == SCHEMA
    assert rec["failures"] == 1 and rec["transport_success"] is not None and rec["tipped"] is not None
    assert "transport success" in capsys.readouterr().out
    png = tmp_path / "t.png"
    assert main(["render", "--policy", "alg2", "--scenario", "transport", "--out", str(png), "--seconds", "8"]) == 0
    assert png.stat().st_size > 0


def test_oracle_recovers_around_stuck_robots_and_never_beats_the_event_bound():
    """Stuck robots are obstacles: the oracle's targets never ask a robot to pass one, so it recovers from every
    stuck event, and never faster than the event's own (clock-aware, obstacle-aware) bound."""
    cfg = EnvConfig(n_robots=8, episode_s=40.0, delta_rad=0.05,
                    fault_events=[(8.0, "stuck", 1), (8.0, "stuck", 5), (20.0, "crash", 3)])
    for seed in range(4):
        tr = trace_episode("oracle", cfg, seed)
        events = [e for e in tr["events"] if e["kind"] in ("stuck", "crash")]
        assert len(events) == 3
        for k, e in enumerate(events):
            assert e["recovery_time_s"] is not None
            # An event's bound is of the state right after it: compare only where no other event came before the
            # recovery (the two stuck robots arrive in one tick: the second event's state has both).
            later = [f for f in events[k + 1 :] if f["time_s"] <= e["time_s"] + e["recovery_time_s"]]
            if not later and e["lower_bound_s"] is not None and e["recovery_time_s"] > 0:
                assert e["recovery_time_s"] >= e["lower_bound_s"] - 1e-9


def test_oracle_targets_never_cross_a_stuck_robot():
    """After stuck events every live robot's target lies in the arc between the stuck robots it started in."""
    from swarm_env.baselines.oracle import OraclePolicy

    cfg = EnvConfig(n_robots=12, episode_s=12.0, delta_rad=0.02,
                    fault_events=[(2.0, "stuck", 1), (2.0, "stuck", 4), (2.0, "stuck", 8)])
    pol = OraclePolicy(cfg)
    crossed = checked = 0

    def check(core) -> None:
        nonlocal crossed, checked
        if core.tick[0] != 25:  # a few ticks after the events, with the plan made
            return
        for b in range(core.B):
            stuck = np.sort(core.angle_rad[b, core.present[b] & ~core.live[b]])
            for i in np.flatnonzero(core.live[b]):
                x, q = pol.position[b, i], pol.target[b, i]
                # Angles of stuck robots strictly between the robot and its target (either way round).
                lo, hi = min(x, q), max(x, q)
                k = np.floor((hi - stuck) / (2 * np.pi)) - np.ceil((lo - stuck) / (2 * np.pi)) + 1
                crossed += int(np.sum(np.maximum(k, 0)))
                checked += 1

    run_episodes(pol, cfg, list(range(24)), on_tick=check)
    assert checked > 0 and crossed == 0


def test_oracle_tightens_the_ring_when_stuck_robots_wall_off_the_goal():
    """Where stuck robots make G(delta) unreachable (an event bound of None), the oracle does not give up: it
    closes the gaps as far as the obstacles allow (holding still would leave the largest gap as it was)."""
    cfg = EnvConfig(n_robots=12, episode_s=30.0, delta_rad=0.02,
                    fault_events=[(1.0, "stuck", 1), (1.0, "stuck", 4), (1.0, "stuck", 7), (1.0, "stuck", 10)])
    walled = 0
    for seed in range(16):
        tr = trace_episode("oracle", cfg, seed)
        if tr["events"][-1]["lower_bound_s"] is not None:
            continue
        walled += 1
        at_event = tr["max_gap_rad"][round(1.0 / cfg.tick_s)]
        assert tr["record"]["final_max_gap_rad"] < at_event - 1e-3
    assert walled >= 2


def test_every_suite_plans_every_registered_policy_and_leaves_privileged_giants_out():
    """Planning a board never builds a config the board will not run: Algorithm 1's whole-ring view of a
    3000-robot ring is refused by EnvConfig itself (its memory), so the board must leave that variant out before
    anything builds it."""
    import swarm_env
    from swarm_env.evaluation import board
    from swarm_env.evaluation.suites import SUITES

    names = [s.name for s in swarm_env.registered_policies()]
    for name, suite in SUITES.items():
        tasks, not_run = board.plan(names, suite.entries(), 1)
        assert tasks, name
        configs = {(sc.id, label): cfg for sc, _ in suite.entries() for label, cfg in sc.configs()}
        # left out: Algorithm 1's giant whole-ring views, and the variants a rule refuses when built (a 3-hop
        # window on a k = 1 layout)
        assert all(p == "alg1" or not board.builds(p, configs[(sc, var)]) for p, sc, var in not_run), (name, not_run)
    _, not_run = board.plan(["alg1", "midpoint"], SUITES["v1"].entries(), 1)
    assert ("alg1", "scale-test-v1", "n10000") in not_run
