"""Tune the consensus rule's parameters on one track's train split with optuna (TPE), and ship the best set.

    python -m studies.tune_baselines --track precision [--suite v1-train] [--trials 60] [--seed 0] [--write]

One study per track: a seeded TPE sampler (optuna's ``TPESampler``, 12 random start-up trials) searches the space
below; every trial runs ``swarm_env.baselines.consensus.ConsensusPolicy`` with the trial's parameters on every
episode of the track's train-split scenarios of ``--suite`` (a train suite: test ids are refused) and scores it
with that suite's scoring; the objective is the IQM of the episode scores (the board's statistic). The first trials
are the hand-set registered rules (``feedforward``, ``faultaware``, ``filtered``) and, for v2, the track's v1
tuned parameters (``WARM_START``), so the study starts from the best of them. The study runs in this process,
one episode batch at a time (the machine may be shared: run it under ``nice``); it takes a few minutes per track
on 2 cores.

``--write`` stores the best parameters, their train IQM, the number of trials, the search space and this command
in ``baselines/tuned/<suite's version>.json`` (the file the ``tuned_<track>`` policies read), keeping the other
tracks' entries. Without it the study only prints.

Search space (``SPACE``): window 1 .. k_hops + 1 hops; gain 0.3 .. 3 (log); momentum 0 .. 0.8; feedforward
0 .. 1.5; filter_alpha 0.1 .. 1; period_mix 0 .. 1; learn_period yes / no; jump off or 0.2 .. 2 local mean gaps
(log); boost 1 .. 4; alarm_periods 1 .. 10; skip_stuck yes / no; deadband 0 .. 0.1 local mean gaps.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.baselines.consensus import (
    ConsensusParams,
    ConsensusPolicy,
    fault_aware,
    feed_forward,
    filtered,
    tuned_params,
)
from swarm_env.evaluation import harness
from swarm_env.evaluation.harness import run_episodes
from swarm_env.evaluation.scenarios import get_version
from swarm_env.evaluation.scores import iqm_with_ci
from swarm_env.evaluation.suites import get_suite
from swarm_env.io import atomic_write_json
from swarm_env.records import label_records

ROOT = Path(__file__).resolve().parents[1]
TUNED_DIR = ROOT / "baselines" / "tuned"
START_UP_TRIALS = 12
WARM_START = {"v2-train": ("v1",)}
"""Suites whose study also starts from another suite's tuned parameters (v2's train splits pose v1's train tasks
under other scores)."""
SPACE = {
    "window": "int 1 .. k_hops + 1", "gain": "float 0.3 .. 3 (log)", "momentum": "float 0 .. 0.8",
    "feedforward": "float 0 .. 1.5", "filter_alpha": "float 0.1 .. 1", "period_mix": "float 0 .. 1",
    "learn_period": "bool", "jump": "off (inf) or float 0.2 .. 2 (log)", "boost": "float 1 .. 4",
    "alarm_periods": "float 1 .. 10", "skip_stuck": "bool", "deadband": "float 0 .. 0.1",
}
"""The search space, as written into the tuned file."""


def entries(suite_name: str, track: str) -> list[tuple[Any, int]]:
    """(scenario, episodes per variant) of ``track`` in the train suite ``suite_name`` (ValueError otherwise)."""
    s = get_suite(suite_name)
    if s.split != "train":
        raise ValueError(f"suite {suite_name!r} is not a train split; tune on a train suite (e.g. v1-train)")
    out = [(sc, eps) for sc, eps in s.entries() if sc.track == track]
    if not out:
        raise ValueError(f"suite {suite_name!r} has no scenario of track {track!r}; tracks: "
                         f"{', '.join(sorted({sc.track for sc, _ in s.entries() if sc.track}))}")
    if any(sc.transport is not None for sc, _ in out):
        raise ValueError(f"track {track!r} runs on the pymunk backend (transport): not tuned here")
    return out


def references(suite_name: str, track: str) -> list[dict[str, Any]]:
    """The records of the suite scoring's reference policies (the oracle, for scores relative to it) on the track's
    train episodes, run once per study; [] where the scoring needs none."""
    scoring = get_suite(suite_name).scoring
    out: list[dict[str, Any]] = []
    for sc, eps in entries(suite_name, track):
        if sc.score_kind in getattr(scoring, "reference_kinds", ()):
            for ref in getattr(scoring, "references", ()):
                out += harness.evaluate(ref, sc, episodes=eps, progress=False)
    return out


def evaluate(params: ConsensusParams, suite_name: str, track: str, refs: list[dict[str, Any]] | None = None
             ) -> tuple[float, list[list[float]]]:
    """(IQM, scores per task) of the rule with ``params`` on every train episode of ``track`` under the suite's
    scoring (``refs``: the reference records it needs, from ``references``)."""
    scoring = get_suite(suite_name).scoring
    tasks, records = [], []
    for sc, eps in entries(suite_name, track):
        seeds = sc.seeds(eps)
        for v, (label, cfg) in enumerate(sc.configs()):
            pol = ConsensusPolicy(cfg, params)
            recs = run_episodes(pol, cfg, seeds[v * eps : (v + 1) * eps])
            records.append((sc, label_records(recs, policy="tuning", scenario=sc.id, variant=label,
                                              first_episode=v * eps)))
    flat = [r for _, rs in records for r in rs]
    scorer = scoring.prepare(flat + (refs or [])) if hasattr(scoring, "prepare") else scoring
    for sc, rs in records:
        tasks.append([scorer.score(r, sc.score_kind) for r in rs])
    return iqm_with_ci(tasks)[0], tasks


def suggest(trial: Any, k_hops: int) -> ConsensusParams:
    """A point of ``SPACE``."""
    use_jump = trial.suggest_categorical("use_jump", [False, True])
    return ConsensusParams(
        window=trial.suggest_int("window", 1, k_hops + 1),
        gain=trial.suggest_float("gain", 0.3, 3.0, log=True),
        momentum=trial.suggest_float("momentum", 0.0, 0.8),
        feedforward=trial.suggest_float("feedforward", 0.0, 1.5),
        filter_alpha=trial.suggest_float("filter_alpha", 0.1, 1.0),
        period_mix=trial.suggest_float("period_mix", 0.0, 1.0),
        learn_period=trial.suggest_categorical("learn_period", [False, True]),
        jump=trial.suggest_float("jump", 0.2, 2.0, log=True) if use_jump else math.inf,
        boost=trial.suggest_float("boost", 1.0, 4.0),
        alarm_periods=trial.suggest_float("alarm_periods", 1.0, 10.0),
        skip_stuck=trial.suggest_categorical("skip_stuck", [False, True]),
        deadband=trial.suggest_float("deadband", 0.0, 0.1),
    )


def as_trial(p: ConsensusParams) -> dict[str, Any]:
    """A parameter set as the study's trial values (for ``enqueue_trial``)."""
    d = {k: v for k, v in p.to_dict().items() if k != "jump"}
    d["use_jump"] = not math.isinf(p.jump)
    if d["use_jump"]:
        d["jump"] = min(max(p.jump, 0.2), 2.0)
    return d


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--track", required=True, help="the track to tune (precision, scale, resilience, realism, bodies)")
    ap.add_argument("--suite", default="v1-train", help="a train suite (default v1-train)")
    ap.add_argument("--trials", type=int, default=60, help="trials of the study (default 60)")
    ap.add_argument("--seed", type=int, default=0, help="the TPE sampler's seed (default 0)")
    ap.add_argument("--write", action="store_true", help="store the best parameters in baselines/tuned/")
    args = ap.parse_args(argv)
    if args.trials < 1:
        raise SystemExit("--trials must be >= 1")
    try:
        import optuna
    except ImportError:
        raise SystemExit('the study needs optuna: pip install "swarm_env[dev]"') from None
    ents = entries(args.suite, args.track)
    k_hops = ents[0][0].configs()[0][1].k_hops
    cfg0 = ents[0][0].configs()[0][1]

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=args.seed, n_startup_trials=START_UP_TRIALS)
    study = optuna.create_study(direction="maximize", sampler=sampler, study_name=f"{args.suite}-{args.track}")
    for make in (feed_forward, fault_aware, filtered):
        study.enqueue_trial(as_trial(make(cfg0).params))
    for version in WARM_START.get(args.suite, ()):
        try:
            study.enqueue_trial(as_trial(tuned_params(args.track, version)))
        except ValueError:
            pass  # that suite's file has no entry for this track
    start = time.perf_counter()
    refs = references(args.suite, args.track)

    def objective(trial: Any) -> float:
        return evaluate(suggest(trial, k_hops), args.suite, args.track, refs)[0]

    study.optimize(objective, n_trials=args.trials, show_progress_bar=True)
    best = study.best_trial
    params = suggest(optuna.trial.FixedTrial(best.params), k_hops)
    iqm, tasks = evaluate(params, args.suite, args.track, refs)
    minutes = (time.perf_counter() - start) / 60
    print(f"{args.suite} {args.track}: best IQM {iqm:.3f} after {args.trials} trials ({minutes:.1f} min); "
          f"per task mean {[round(float(np.mean(t)), 3) for t in tasks]}")
    print(json.dumps(params.to_dict()))
    if args.write:
        version = get_suite(args.suite).ranks_on or args.suite
        path = TUNED_DIR / get_version(version).tuned_file
        data = json.loads(path.read_text()) if path.exists() else {}
        data = {"suite": version, "tuned_on": args.suite,
                "about": "consensus rule parameters tuned per track on the train split with optuna's TPE sampler "
                         "(studies/tune_baselines.py); the tuned_<track> policies read them",
                "search_space": SPACE, "tracks": {**data.get("tracks", {})}}
        data["tracks"][args.track] = {
            "params": params.to_dict(), "train_iqm": round(iqm, 4), "trials": args.trials, "sampler_seed": args.seed,
            "episodes": sum(len(t) for t in tasks),
            "command": f"python -m studies.tune_baselines --track {args.track} --suite {args.suite} "
                       f"--trials {args.trials} --seed {args.seed} --write",
        }
        data["tracks"] = dict(sorted(data["tracks"].items()))
        atomic_write_json(path, data)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
