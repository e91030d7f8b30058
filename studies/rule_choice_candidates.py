"""Train-split scores of rule-choice candidates on the v3 tracks, against the strongest registered local rule.

    python -m studies.rule_choice_candidates --policies ppo,adaptive_heavyball,faultaware
    python -m studies.rule_choice_candidates --policies runs/<run>/best.zip --reference adaptive_heavyball
    python -m studies.rule_choice_candidates --policies "adaptive_heavyball[gain=1.5]" --tracks sparse
    python -m studies.rule_choice_candidates --policies ppo --tracks hidden \
        --hidden-box "30,34;7,10;0.3,0.4;0.03,0.045"

Every policy runs on each v3 track's train split (``track_scenarios(3, "train", track)``: the train board's
episodes and seeds; ``swarm_env.train.evaluate.evaluate_scenario``, which refuses a test split). A policy is a
registered name, a checkpoint ``.zip`` path (a rule-choice checkpoint with ``@b_move,b_rest``: those stop margins
instead of its sidecar's, ``agents.rule_choice.RuleChoicePolicy.decide``; ``#estimate=1,...``: that stop gate
instead of its sidecar's, ``RuleChoicePolicy.stop_allowed``; ending in ``+envelope``: its network's input clamped to
the feature envelope of its own training curriculum, ``RuleChoicePolicy.within_envelope``), or an adaptive rule
with overrides ``name[key=value,...]``, or ``goal_stop:<rule>``: the privileged teacher of the rule-choice DAgger
(``GoalStopTeacher``). Printed:
the IQM per track, and for every policy but the references P(policy > reference) with its 95 % bootstrap CI
(``swarm_env.evaluation.scores.compare_pair``, the boards' statistic) against the strongest of the ``--reference``
rules on that track (the one with the highest train IQM). ``--json`` writes every number.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from collections.abc import Sequence
from typing import Any

TRACKS = ("sparse", "hidden", "adversarial", "bias", "heterogeneous", "resilience")
REFERENCES = ("adaptive_heavyball,wmsr,bias_filter,faultaware,tuned_realism,tuned_bodies,heavyball_rest,"
              + ",".join(f"{family}_tuned_{t}" for family in ("adaptive", "consensus") for t in TRACKS))
"""The registered local rules that can be a v3 track's strongest: the rules on v3 layouts, the resting rule and
each track's tuned adaptive and tuned consensus rules (a rule with a window wider than k + 1 refuses the k = 1
tracks and is left out there; the 3-hop v2 tuned rules refuse them all)."""


class GoalStopTeacher:
    """The privileged teacher of the rule-choice DAgger, as a policy: ``rule``'s command, and exactly 0 from every
    robot of an environment whose ring is in G (the largest gap between the honest live robots at most 2 pi / n +
    delta, read from the rollout's state snapshot)."""

    privileged = True

    def __init__(self, config: Any, rule: str) -> None:
        import swarm_env

        self.rule = swarm_env.make_policy(rule, config)
        self.snapshot: Any = None

    def observe_state(self, state: Any) -> None:
        self.snapshot = state

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        import numpy as np

        act, _ = self.rule.predict(observation, state, episode_start)
        s = self.snapshot
        n_env, n = s.angle_rad.shape
        in_g = np.zeros(n_env, bool)
        for b in range(n_env):
            ang = np.sort(np.mod(s.angle_rad[b][s.live[b] & s.honest[b]], 2 * np.pi))
            if len(ang) >= 2:
                gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
                in_g[b] = gaps.max() <= 2 * np.pi / len(ang) + s.config.delta_rad
        out = np.where(in_g[:, None], 0.0, np.asarray(act, np.float32).reshape(n_env, n))
        return out.reshape(-1, 1).astype(np.float32), state


CHOICES: dict[str, Any] = {"on": False, "counts": None}
"""While ``on`` (``scores(..., choices=True)``), every rule-choice checkpoint loaded adds its robots' choices to
``counts`` (``MemoryInputs.choice_counts``), one array for every load of the run."""


def _counting(pol: Any) -> Any:
    import numpy as np

    if CHOICES["on"] and getattr(pol.policy, "CHOICE", False):
        if CHOICES["counts"] is None:
            CHOICES["counts"] = np.zeros(len(pol.policy.memory["rules"]))
        pol.inputs.choice_counts = CHOICES["counts"]
    return pol


def factory(name: str) -> Any:
    """A registered name as is; a factory for a checkpoint path, an adaptive rule with overrides or the privileged
    teacher ``goal_stop:<rule>`` (``GoalStopTeacher``)."""
    if name.startswith("goal_stop:"):
        rule = name.split(":", 1)[1]
        return lambda cfg: GoalStopTeacher(cfg, rule)
    spec, plus, extra = name.partition("+")
    if plus and extra != "envelope":
        raise ValueError(f"{name!r}: the only suffix after '+' is 'envelope'")
    head, _, gate = spec.partition("#")
    path, _, margin = head.partition("@")
    if path.endswith(".zip"):
        from swarm_env.agents.learned import LearnedPolicy
        from swarm_env.agents.memory import parse_stop_gate, validate_stop_gate

        variant: dict[str, Any] = {}  # this spec's own copy of the network

        def load(cfg: Any) -> Any:
            pol = _counting(LearnedPolicy(cfg, checkpoint=path))
            if not (margin or gate or plus):
                return pol
            if not getattr(pol.policy, "CHOICE", False):
                raise ValueError(f"{name!r}: stop margins, gates and envelopes are for a rule-choice checkpoint")
            if "net" not in variant:
                # a process shares one network per checkpoint (agents.checkpoint.load_policy_network): a spec changes
                # a copy, so the checkpoint as shipped and every other spec keep their own settings
                net = copy.deepcopy(pol.policy)
                if margin:  # '@b_move,b_rest' replace the sidecar's stop margins
                    net.stop_margin = tuple(float(v) for v in margin.split(","))
                    if len(net.stop_margin) != 2:
                        raise ValueError(f"{name!r}: give '@b_move,b_rest' after the path")
                if gate:  # '#reference=share,...' replaces its stop gate
                    net.stop_gate = validate_stop_gate(parse_stop_gate(gate, name), net.memory, name)
                if plus:  # '+envelope': the feature envelope of the checkpoint's own curriculum
                    from swarm_env.train.ppo import training_envelope

                    net.set_feature_envelope(training_envelope(pol.metadata, net.memory["features"]))
                variant["net"] = net
            pol.policy = pol.inputs.policy = variant["net"]
            return pol

        return load
    if "[" in name:
        from swarm_env.agents.rule_choice import rule_from_registry
        from swarm_env.baselines.adaptive import RULES

        def build(cfg: Any) -> Any:
            r = rule_from_registry(name, cfg)
            return RULES[r["rule"]](cfg, params=r["params"])

        return build
    return name


def sub_box(text: str) -> dict[str, Any]:
    """The hidden track's train variant with its draw ranges cut to ``text`` ("n_lo,n_hi;k_lo,k_hi;speed_lo,speed_hi;
    delta_lo,delta_hi": robots, period ticks, m/s, rad) as config overrides, with the nominal values at the middles
    as the track builds them. ValueError unless the box lies inside the train ranges (a part of the train split, never
    a test value)."""
    from swarm_env.evaluation.scenarios import track_scenarios

    (sc,) = track_scenarios(3, "train", "hidden")
    ((_, cfg),) = sc.variants
    train = {name: (lo, hi) for name, lo, hi in cfg["draw"]}
    parts = [p.split(",") for p in text.split(";")]
    if len(parts) != len(train) or any(len(p) != 2 for p in parts):
        raise ValueError(f"--hidden-box {text!r}: give 'lo,hi' for each of {', '.join(train)}, separated by ';'")
    box = {}
    for (name, (lo, hi)), (a, b) in zip(train.items(), parts, strict=True):
        a, b = (int(a), int(b)) if isinstance(lo, int) else (float(a), float(b))
        if not lo <= a <= b <= hi:
            raise ValueError(f"--hidden-box: {name} {a}..{b} is not inside its train range {lo}..{hi}")
        box[name] = (a, b)
    mid = {name: (a + b) // 2 if isinstance(a, int) else (a + b) / 2 for name, (a, b) in box.items()}
    return {**mid, "draw": tuple((name, a, b) for name, (a, b) in box.items())}


def scores(name: str, track: str, episodes: int | None, overrides: dict[str, Any] | None = None,
           choices: bool = False) -> dict[str, Any]:
    """{"iqm", "tasks": {variant: [score per episode]}, "fail_rate"} of ``name`` on ``track``'s v3 train split
    (``overrides``: config fields replaced in every variant, e.g. ``sub_box``'s); with ``choices``, for a rule-choice
    checkpoint, also "choices": the share of the live robot-ticks that chose each of its rules."""
    import numpy as np

    from swarm_env.evaluation.scenarios import track_scenarios
    from swarm_env.evaluation.suites import evaluate_scenario
    from swarm_env.train.evaluate import training_scenario

    (sc,) = track_scenarios(3, "train", track)
    training_scenario(sc.id)  # refuses a test split
    pol = factory(name)
    if not isinstance(pol, str):
        from swarm_env.train.evaluate import _Deterministic, for_config

        inner = pol
        pol = lambda cfg: _Deterministic(for_config(inner, cfg), True)  # noqa: E731
    CHOICES.update(on=choices, counts=None)
    try:
        res = evaluate_scenario(pol, sc.id, episodes, overrides=overrides)
    finally:
        counts = CHOICES["counts"]
        CHOICES.update(on=False, counts=None)

    def median(key: str) -> float | None:
        vals = [r[key] for r in res["records"] if r.get(key) is not None]
        return float(np.median(vals)) if vals else None

    unformed = [r for r in res["records"] if r.get("formed_at_s") is None and r.get("final_max_gap_excess_rad")
                is not None]
    extra = {"choices": (counts / max(counts.sum(), 1.0)).tolist()} if counts is not None else {}
    return {**extra, "iqm": float(res["iqm"]), "fail_rate": float(res["fail_rate"]),
            "tasks": {v: [float(s) for s in per] for v, per in res["tasks"].items()},
            "time_to_goal_median_s": median("time_to_goal_s"), "formed_at_median_s": median("formed_at_s"),
            "never_formed": [{"episode": int(r["episode"]), "reached_goal": bool(r.get("reached_goal")),
                              "delta_rad": float(r["delta"]), "final_excess_rad": float(r["final_max_gap_excess_rad"])}
                             for r in unformed]}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.rule_choice_candidates", description=__doc__.split("\n\n")[0])
    p.add_argument("--policies", required=True, help="comma-separated names, .zip paths or rule[key=value] variants "
                   "(separate with ';' when a variant has several overrides)")
    p.add_argument("--reference", default=REFERENCES, help=f"comma-separated reference rules (default {REFERENCES})")
    p.add_argument("--tracks", default=",".join(TRACKS), help="comma-separated tracks (default: all six)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per variant (default: the train board's)")
    p.add_argument("--times", action="store_true", help="also print the median time to G and time from which "
                   "formed")
    p.add_argument("--failed", action="store_true", help="also print, per episode never formed, whether it reached "
                   "G and the final largest gap's excess over 2 pi / n against its delta")
    p.add_argument("--choices", action="store_true", help="also print, for each rule-choice checkpoint, the share of "
                   "its live robot-ticks that chose each rule")
    p.add_argument("--hidden-box", default=None, help="run the hidden track with its draws cut to this part of its "
                   "train ranges: 'n_lo,n_hi;k_lo,k_hi;speed_lo,speed_hi;delta_lo,delta_hi' (robots, period ticks, "
                   "m/s, rad), e.g. its upper corner '30,34;7,10;0.3,0.4;0.03,0.045'")
    p.add_argument("--json", default=None, help="write every number to this JSON file")
    a = p.parse_args(argv)
    from swarm_env.evaluation.scores import compare_pair
    from swarm_env.io import atomic_write_json

    sep = ";" if ";" in a.policies else ","
    names = [n.strip() for n in a.policies.split(sep) if n.strip()]
    refs = [n.strip() for n in a.reference.split(",") if n.strip()]
    tracks = [t for t in a.tracks.split(",") if t]
    box = sub_box(a.hidden_box) if a.hidden_box else None
    table: dict[str, dict[str, Any]] = {}
    seconds: dict[str, float] = {}
    for n in dict.fromkeys([*refs, *names]):
        t0 = time.perf_counter()
        table[n] = {}
        for tr in tracks:
            try:
                table[n][tr] = scores(n, tr, a.episodes, box if tr == "hidden" else None, a.choices)
            except ValueError as err:
                table[n][tr] = {"refused": str(err).splitlines()[0][:100]}
        seconds[n] = time.perf_counter() - t0
    best = {tr: max((r for r in refs if "iqm" in table[r][tr]), key=lambda r: table[r][tr]["iqm"]) for tr in tracks}
    print("strongest reference per track: " + ", ".join(f"{tr} {best[tr]} {table[best[tr]][tr]['iqm']:.3f}"
                                                       for tr in tracks))
    print("| policy | " + " | ".join(tracks) + " | seconds |")
    print("|---|" + "---:|" * (len(tracks) + 1))
    comparisons: dict[str, dict[str, Any]] = {}
    for n in table:
        cells = []
        comparisons[n] = {}
        for tr in tracks:
            r = table[n][tr]
            if "iqm" not in r:
                cells.append("refuses")
                continue
            cell = f"{r['iqm']:.3f}"
            if n not in refs:
                ref = table[best[tr]][tr]
                keys = sorted(ref["tasks"])
                c = compare_pair(n, [r["tasks"][k] for k in keys], best[tr], [ref["tasks"][k] for k in keys])
                comparisons[n][tr] = {**c, "delta_iqm": r["iqm"] - ref["iqm"]}
                cell += f" (P {c['p']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}])"
            cells.append(cell)
        print(f"| {n} | " + " | ".join(cells) + f" | {seconds[n]:.0f} |", flush=True)
    if a.times:
        print("\nmedian time to G / median time from which formed (s), over the episodes that reach it:")
        print("| policy | " + " | ".join(tracks) + " |")
        print("|---|" + "---:|" * len(tracks))
        for n in table:
            def cell(r: dict[str, Any]) -> str:
                if "iqm" not in r:
                    return "refuses"
                g, f = r["time_to_goal_median_s"], r["formed_at_median_s"]
                return f"{'-' if g is None else f'{g:.1f}'} / {'-' if f is None else f'{f:.1f}'}"

            print(f"| {n} | " + " | ".join(cell(table[n][tr]) for tr in tracks) + " |")
    if a.choices:
        print("\nshare of the live robot-ticks that chose each rule, in the checkpoint's order:")
        for n in table:
            for tr in tracks:
                share = table[n][tr].get("choices")
                if share:
                    print(f"{n} {tr}: " + " / ".join(f"{v:.3f}" for v in share))
    if a.failed:
        print("\nepisodes never formed: reached G at all?, the final largest gap over 2 pi / n (rad) / delta (rad):")
        for n in table:
            for tr in tracks:
                bad = table[n][tr].get("never_formed", [])
                if bad:
                    cells = ", ".join(f"{'G' if b['reached_goal'] else 'no G'} {b['final_excess_rad']:.3f}/"
                                      f"{b['delta_rad']:.3f}" for b in bad)
                    print(f"{n} {tr} ({len(bad)}): {cells}")
    if a.json:
        atomic_write_json(a.json, {"tracks": tracks, "strongest": best, "scores": table, "vs_strongest": comparisons,
                                   "seconds": seconds}, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
