"""Tune a local rule's parameters on one track's train split with optuna (TPE), and ship the best set.

    python -m studies.tune_baselines --track precision [--suite v1-train] [--trials 60] [--seed 0] [--write]
    python -m studies.tune_baselines --suite v3-train --track <t> --rule wmsr --trials 40 --write
    python -m studies.tune_baselines --suite v3-provisional --table      # the adaptive rules against the others

``--rule`` picks the rule: ``consensus`` (default, ``swarm_env.baselines.consensus.ConsensusPolicy``, the
``tuned_<track>`` policies) or one of the adaptive rules of ``swarm_env.baselines.adaptive`` (``adaptive_heavyball``,
``wmsr``, ``bias_filter``, ``heavyball_rest``), each with its own search space (``ADAPTIVE_SPACES``); an adaptive rule's
study starts from its registered defaults. Its best set goes to ``baselines/tuned/v3.json`` under
``rules.<rule>.tracks.<track>`` (read by ``tuned=<track>`` of the rule; ``tuned=<track>-provisional`` for the
provisional suite), the consensus rule's to its version's file under ``tracks``, as before. The registered
``adaptive_tuned_<track>`` rule of a v3 track is whichever adaptive rule reached the highest train IQM in its study
there.

``--suite v3-provisional`` is a train suite of this module (``PROVISIONAL``): one track per lever of the v3 tracks
(sparse sensing at k = 1, hidden per-episode draws, adversaries at k = 1 and 2, sensor bias, heterogeneous speeds
and periods), built from the config's lever fields and scored under the v2 formation score: the levers apart
from any benchmark version's choices of knobs. ``--table`` runs ``TABLE_POLICIES`` (registered
parameters), each adaptive rule with the parameters tuned on each track where the tuned file has them, and the
consensus rule with the parameters of its version's file (not on the provisional suite), on every
track of the suite and prints the IQM of each rule per track (``refuses``: the rule's factory rejects the track's
layout, e.g. a tuned window wider than k_hops + 1; ``-``: no tuned entry).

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
import contextlib
import fcntl
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.baselines import adaptive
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
from swarm_env.evaluation.scenario import Scenario
from swarm_env.evaluation.scenarios import get_version
from swarm_env.evaluation.scores import V2_SCORING, iqm_with_ci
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


RULE_CHOICES = ("consensus", *adaptive.RULES)
"""What ``--rule`` accepts."""
_HEAVY_BALL_SPACE: dict[str, tuple] = {
    "window": ("int", 1, "k+1"), "gain": ("float", 0.3, 2.0, True), "momentum_scale": ("float", 0.0, 1.5),
    "momentum_max": ("float", 0.3, 0.95), "feedforward": ("float", 0.0, 1.2),
    "estimate_rate": ("float", 0.005, 0.5, True), "period_mix": ("float", 0.0, 1.0), "deadband": ("float", 0.0, 0.1),
}
ADAPTIVE_SPACES: dict[str, dict[str, tuple]] = {
    "adaptive_heavyball": _HEAVY_BALL_SPACE,
    "heavyball_rest": {**_HEAVY_BALL_SPACE, "estimate_share": ("float", 0.25, 1.5),
                       "ideal_share": ("float", 0.25, 1.5)},
    "wmsr": {
        "window": ("int", 1, "k+1"), "trim": ("int", 0, "window"), "gain": ("float", 0.3, 2.0, True),
        "momentum": ("float", 0.0, 0.8), "feedforward": ("float", 0.0, 1.2), "distrust": ("float", 0.0, 1.5),
        "glue": ("float", 0.0, 0.6), "estimate_rate": ("float", 0.005, 0.5, True), "period_mix": ("float", 0.0, 1.0),
        "deadband": ("float", 0.0, 0.1),
    },
    "bias_filter": {
        "window": ("int", 1, "k+1"), "gain": ("float", 0.3, 2.0, True), "momentum": ("float", 0.0, 0.8),
        "feedforward": ("float", 0.0, 1.2), "bias_rate": ("float", 0.01, 1.0, True),
        "bias_gate": ("float", 0.05, 2.0, True), "estimate_rate": ("float", 0.005, 0.5, True),
        "period_mix": ("float", 0.0, 1.0), "deadband": ("float", 0.0, 0.1),
    },
}
"""Per adaptive rule, each field's range: ("int", low, high) or ("float", low, high[, log]); "k+1" is k_hops + 1
and "window" the trial's window."""

PROVISIONAL_SUITE = "v3-provisional"


def _ideal(n: int) -> float:
    return 2 * math.pi / n


def _v(label: str, n: int, delta_x_ideal: float = 0.1, episode_s: float = 60.0, **fields: Any
       ) -> tuple[str, dict[str, Any]]:
    return label, {"n_robots": n, "delta_rad": delta_x_ideal * _ideal(n), "episode_s": episode_s, **fields}


PROVISIONAL: dict[str, tuple[str, tuple[tuple[str, dict[str, Any]], ...]]] = {
    "sparse": ("k = 1, sensing range 0.8 x the ideal gap for the first 20 s, 30 % of speed messages lost", tuple(
        _v(f"n{n}", n, k_hops=1, message_loss_prob=0.3, sensing_range_rad=0.8 * _ideal(n),
           sensing_windows_s=((0.0, 20.0),)) for n in (12, 20))),
    "hidden": ("n, planning periods, speed limit and delta drawn per episode, not told", (
        ("draw", {"n_robots": 16, "delta_rad": 0.04, "episode_s": 60.0,
                  "draw": {"n_robots": (8, 40), "period_ticks": (3, 8), "max_speed_mps": (0.1, 0.3),
                           "delta_rad": (0.02, 0.06)}}),)),
    "adversarial": ("10-25 % adversaries (false speeds, false relayed gaps or splitting), k = 1 and 2", tuple(
        _v(f"n{n}-k{k}", n, k_hops=k, adversary_share=(0.1, 0.25)) for n, k in ((12, 1), (20, 2)))),
    "bias": ("a constant sensor bias per robot, up to 0.06 x the ideal gap", tuple(
        _v(f"n{n}", n, sensor_bias_rad=0.06 * _ideal(n)) for n in (12, 20))),
    "heterogeneous": ("top speeds 0.3-1 x the nominal and periods 5-12 ticks per robot, not told", tuple(
        _v(f"n{n}", n, speed_factor_range=(0.3, 1.0), period_max_ticks=12) for n in (12, 20))),
}
"""The provisional train tracks, one per lever (``python -m studies.levers_check`` shows each lever acting):
(description, variants) on the paper's circle."""
PROVISIONAL_EPISODES = 8
PROVISIONAL_SEED = 31_000
TABLE_POLICIES = ("midpoint", "faultaware", "tuned_precision", "tuned_realism", *adaptive.RULES)
"""The rules ``--table`` compares: the strongest existing local rules and the adaptive ones."""


def provisional_entries() -> list[tuple[Scenario, int]]:
    """(scenario, episodes per variant) of every provisional track."""
    return [(Scenario(f"{track}-provisional", 3, desc, variants, episodes=PROVISIONAL_EPISODES,
                      seed=PROVISIONAL_SEED + 100 * i, track=track, split="train"), PROVISIONAL_EPISODES)
            for i, (track, (desc, variants)) in enumerate(PROVISIONAL.items())]


def _scoring(suite_name: str) -> Any:
    return V2_SCORING if suite_name == PROVISIONAL_SUITE else get_suite(suite_name).scoring


def entries(suite_name: str, track: str) -> list[tuple[Any, int]]:
    """(scenario, episodes per variant) of ``track`` in the train suite ``suite_name`` (ValueError otherwise)."""
    if suite_name == PROVISIONAL_SUITE:
        out = [(sc, eps) for sc, eps in provisional_entries() if sc.track == track]
        if not out:
            raise ValueError(f"suite {suite_name!r} has no track {track!r}; tracks: {', '.join(PROVISIONAL)}")
        return out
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
    scoring = _scoring(suite_name)
    out: list[dict[str, Any]] = []
    for sc, eps in entries(suite_name, track):
        if sc.score_kind in getattr(scoring, "reference_kinds", ()):
            for ref in getattr(scoring, "references", ()):
                out += harness.evaluate(ref, sc, episodes=eps, progress=False)
    return out


def make_rule(params: Any, config: Any) -> Any:
    """The policy of ``params`` (consensus or adaptive parameters) for the public view of ``config``, or the
    registered policy of that name when ``params`` is a string."""
    public = config.public()
    if isinstance(params, str):
        from swarm_env.policies import make_policy

        return make_policy(params, config)
    if isinstance(params, ConsensusParams):
        return ConsensusPolicy(public, params)
    return adaptive.RULES[params.RULE](public, params)


def evaluate(params: Any, suite_name: str, track: str, refs: list[dict[str, Any]] | None = None
             ) -> tuple[float, list[list[float]]]:
    """(IQM, scores per task) of the rule with ``params`` (a parameter set, or a registered policy's name) on every
    train episode of ``track`` under the suite's scoring (``refs``: the reference records it needs, from
    ``references``). The rule is built from the public view of each variant's config."""
    scoring = _scoring(suite_name)
    tasks, records = [], []
    for sc, eps in entries(suite_name, track):
        seeds = sc.seeds(eps)
        for v, (label, cfg) in enumerate(sc.configs()):
            pol = make_rule(params, cfg)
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


def suggest_adaptive(trial: Any, rule: str, k_hops: int) -> Any:
    """A point of ``ADAPTIVE_SPACES[rule]``."""
    vals: dict[str, Any] = {}
    for name, spec in ADAPTIVE_SPACES[rule].items():
        if spec[0] == "int":
            hi = k_hops + 1 if spec[2] == "k+1" else vals["window"] if spec[2] == "window" else spec[2]
            vals[name] = trial.suggest_int(name, spec[1], hi)
        else:
            vals[name] = trial.suggest_float(name, spec[1], spec[2], log=len(spec) > 3 and spec[3])
    return adaptive.RULES[rule].PARAMS(**vals)


def adaptive_as_trial(p: Any, rule: str) -> dict[str, Any]:
    """An adaptive parameter set as trial values, clipped into the search space."""
    out: dict[str, Any] = {}
    for name, spec in ADAPTIVE_SPACES[rule].items():
        v = getattr(p, name)
        out[name] = v if spec[0] == "int" else min(max(float(v), spec[1]), spec[2])
    return out


def table(suite_name: str, policies: tuple[str, ...] = TABLE_POLICIES) -> str:
    """A markdown table of each policy's IQM per track of the suite (registered parameters; ``refuses`` where
    the factory rejects the track's config)."""
    tracks = list(PROVISIONAL) if suite_name == PROVISIONAL_SUITE else sorted(
        {sc.track for sc, _ in get_suite(suite_name).entries() if sc.track and sc.transport is None})
    lines = ["| rule | " + " | ".join(tracks) + " |", "|---|" + "---:|" * len(tracks)]
    print("\n".join(lines), flush=True)
    refs = {track: references(suite_name, track) for track in tracks}
    rows: list[tuple[str, Any]] = [(name, name) for name in policies]
    rows += [(f"{rule} (tuned on the track)", rule) for rule in adaptive.RULES if rule in policies]
    if suite_name != PROVISIONAL_SUITE:  # the consensus rule's tuned files follow the benchmark versions
        rows.append(("consensus (tuned on the track)", "consensus"))
    version = None if suite_name == PROVISIONAL_SUITE else get_suite(suite_name).ranks_on or suite_name
    for label, name in rows:
        cells = []
        for track in tracks:
            what: Any = name
            if label != name:  # the rule's parameters tuned on this track, where the tuned file has them
                try:
                    what = (tuned_params(track, version) if name == "consensus" else
                            adaptive.tuned_params_adaptive(name, tuned_key(suite_name, track)))
                except ValueError:
                    cells.append("-")
                    continue
            try:
                cells.append(f"{evaluate(what, suite_name, track, refs[track])[0]:.3f}")
            except ValueError as err:
                if "window" not in str(err):
                    raise
                cells.append("refuses")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return "\n".join(lines)


def as_trial(p: ConsensusParams) -> dict[str, Any]:
    """A parameter set as the study's trial values (for ``enqueue_trial``)."""
    d = {k: v for k, v in p.to_dict().items() if k != "jump"}
    d["use_jump"] = not math.isinf(p.jump)
    if d["use_jump"]:
        d["jump"] = min(max(p.jump, 0.2), 2.0)
    return d


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--track", help="the track to tune (precision, scale, resilience, realism, bodies; for "
                                    f"{PROVISIONAL_SUITE}: {', '.join(PROVISIONAL)})")
    ap.add_argument("--suite", default="v1-train", help=f"a train suite (default v1-train; or {PROVISIONAL_SUITE})")
    ap.add_argument("--rule", default="consensus", choices=RULE_CHOICES, help="the rule to tune (default consensus)")
    ap.add_argument("--trials", type=int, default=60, help="trials of the study (default 60)")
    ap.add_argument("--seed", type=int, default=0, help="the TPE sampler's seed (default 0)")
    ap.add_argument("--write", action="store_true", help="store the best parameters in baselines/tuned/")
    ap.add_argument("--table", action="store_true", help="print every TABLE_POLICIES rule's IQM per track instead")
    args = ap.parse_args(argv)
    if args.table:
        start = time.perf_counter()
        print(f"{args.suite}: IQM of the episode scores per track (registered parameters)")
        table(args.suite)
        print(f"({(time.perf_counter() - start) / 60:.1f} min)")
        return 0
    if args.track is None:
        raise SystemExit("--track is required (or --table)")
    if args.trials < 1:
        raise SystemExit("--trials must be >= 1")
    try:
        import optuna
    except ImportError:
        raise SystemExit('the study needs optuna: pip install "swarm_env[dev]"') from None
    try:
        ents = entries(args.suite, args.track)
    except ValueError as err:
        raise SystemExit(str(err)) from None
    cfg0 = ents[0][0].configs()[0][1]
    k_hops = min(sc.configs()[0][1].k_hops for sc, _ in ents)
    rule = args.rule

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=args.seed, n_startup_trials=START_UP_TRIALS)
    study = optuna.create_study(direction="maximize", sampler=sampler,
                                study_name=f"{args.suite}-{args.track}-{rule}")
    if rule == "consensus":
        for make in (feed_forward, fault_aware, filtered):
            study.enqueue_trial(as_trial(make(cfg0).params))
        for version in WARM_START.get(args.suite, ()):
            try:
                study.enqueue_trial(as_trial(tuned_params(args.track, version)))
            except ValueError:
                pass  # that suite's file has no entry for this track
    else:
        defaults = adaptive.FACTORIES[rule](cfg0.public().replace(k_hops=k_hops)).params
        study.enqueue_trial(adaptive_as_trial(defaults, rule))
    start = time.perf_counter()
    refs = references(args.suite, args.track)

    def point(trial: Any) -> Any:
        return suggest(trial, k_hops) if rule == "consensus" else suggest_adaptive(trial, rule, k_hops)

    def objective(trial: Any) -> float:
        return evaluate(point(trial), args.suite, args.track, refs)[0]

    study.optimize(objective, n_trials=args.trials, show_progress_bar=True)
    params = point(optuna.trial.FixedTrial(study.best_trial.params))
    iqm, tasks = evaluate(params, args.suite, args.track, refs)
    minutes = (time.perf_counter() - start) / 60
    print(f"{args.suite} {args.track} {rule}: best IQM {iqm:.3f} after {args.trials} trials ({minutes:.1f} min); "
          f"per task mean {[round(float(np.mean(t)), 3) for t in tasks]}")
    print(json.dumps(params.to_dict()))
    if args.write:
        command = (f"python -m studies.tune_baselines --suite {args.suite} --track {args.track} --rule {rule} "
                   f"--trials {args.trials} --seed {args.seed} --write")
        entry = {"params": params.to_dict(), "train_iqm": round(iqm, 4), "trials": args.trials,
                 "sampler_seed": args.seed, "episodes": sum(len(t) for t in tasks), "tuned_on": args.suite,
                 "command": command}
        path = write_entry(args.suite, args.track, rule, entry)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


ABOUT = ("parameters tuned per track on a train split with optuna's TPE sampler (studies/tune_baselines.py): "
         "'tracks', the consensus rule's (the tuned_<track> policies of this version); 'rules', the adaptive "
         "rules' (their tuned=<track>)")
"""What a tuned file says of itself."""


def tuned_key(suite_name: str, track: str) -> str:
    """The key of an adaptive rule's entry in the tuned file: the track's name, ``<track>-provisional`` for the
    provisional suite (what ``tuned=`` takes)."""
    return f"{track}-provisional" if suite_name == PROVISIONAL_SUITE else track


@contextlib.contextmanager
def _locked() -> Any:
    """Hold an exclusive lock (a file in the temp directory) on the tuned files while the block runs: studies run
    side by side then read, update and write a tuned file one at a time, and none loses another's entry."""
    with open(Path(tempfile.gettempdir()) / "swarm_env-tuned.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def write_entry(suite_name: str, track: str, rule: str, entry: dict[str, Any]) -> Path:
    """Store ``entry`` (a tuned set and how it was found) atomically, keeping every other entry of the file: the
    consensus rule's in its version's file under ``tracks``, an adaptive rule's in ``adaptive.TUNED_FILE`` under
    ``rules.<rule>.tracks``. Studies may write the same file at once (``_locked``)."""
    with _locked():
        return _write_entry(suite_name, track, rule, entry)


def _write_entry(suite_name: str, track: str, rule: str, entry: dict[str, Any]) -> Path:
    if rule == "consensus":
        if suite_name == PROVISIONAL_SUITE:
            raise SystemExit(f"the consensus rule's tuned files follow the benchmark versions: tune it on a "
                             f"version's train suite, not {PROVISIONAL_SUITE}")
        version = get_suite(suite_name).ranks_on or suite_name
        path = TUNED_DIR / get_version(version).tuned_file
        data = json.loads(path.read_text()) if path.exists() else {}
        data.update({"suite": version, "tuned_on": suite_name,
                     "about": ABOUT if "rules" in data else "consensus rule parameters tuned per track on the "
                     "train split with optuna's TPE sampler (studies/tune_baselines.py); the tuned_<track> "
                     "policies read them",
                     "search_space": SPACE, "tracks": {**data.get("tracks", {})}})
        entry = {k: v for k, v in entry.items() if k != "tuned_on"}
        data["tracks"][track] = entry
        data["tracks"] = dict(sorted(data["tracks"].items()))
    else:
        path = TUNED_DIR / adaptive.TUNED_FILE
        data = json.loads(path.read_text()) if path.exists() else {}
        data["about"] = ABOUT
        rules = data.setdefault("rules", {})
        slot = rules.setdefault(rule, {})
        slot["search_space"] = {k: list(v) for k, v in ADAPTIVE_SPACES[rule].items()}
        slot["tracks"] = dict(sorted({**slot.get("tracks", {}), tuned_key(suite_name, track): entry}.items()))
        data["rules"] = dict(sorted(rules.items()))
    atomic_write_json(path, data)
    return path


if __name__ == "__main__":
    sys.exit(main())
