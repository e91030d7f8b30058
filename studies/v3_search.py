"""The v3 track search: per track of suite v3, its strongest scripted local rule, that rule blind, and the oracle.

    python -m studies.v3_search                                  # every track, the train split's episodes
    python -m studies.v3_search --tracks sparse bias --episodes 3 --json runs/v3-search.json
    python -m studies.v3_search --deadbands 0.02 0.05        # also every rule with a deadband, at each of these

Only the train split is run. Per track it runs every registered scripted local rule (``swarm-env policies``, tag
``scripted-local``) on the track's train scenario through ``swarm_env.evaluation.suites.evaluate_scenario``, under
the version's scoring; a rule whose factory refuses the track's layout (a window wider than ``k_hops + 1``) is
skipped and named. It then runs

- the **blind diagnostic** (the open-loop test of SMACv2, Ellis et al. 2022): the strongest rule with its
  observation replaced by zeros after tick 0. A track on which the blind rule scores within ``BLIND_MARGIN`` of the
  sighted one does not measure what a policy does with what it sees;
- the strongest rule with the track's lever off (``LEVER_OFF``: the nominal task the lever is put on), to show
  what the lever itself takes away;
- the oracle in rest mode (``OraclePolicy(config, rest=True)``: full information, planned to be at rest in G at
  the formation bound's tick), against the proved ceiling of the score (1).

It prints one table row per track: the strongest rule and its IQM, its fail rate, the blind rule's IQM, its IQM
with the lever off, the oracle's IQM and fail rate, whether the track has headroom (strongest rule <=
``HEADROOM_IQM``) and whether the blind test passes, and below it every rule's IQM.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

BLIND_MARGIN = 0.1
"""A blind rule within this of the sighted one's IQM: the track measures nothing."""
HEADROOM_IQM = 0.75
"""A track has headroom when its strongest scripted local rule's IQM is at most this."""
VERSION = 3
LEVER_OFF: dict[str, dict[str, Any]] = {
    "sparse": {"sensing_range_rad": None, "sensing_windows_s": (), "message_loss_prob": 0.0},
    "hidden": {"draw": ()},
    "adversarial": {"adversary_share": (0.0, 0.0)},
    "bias": {"sensor_bias_rad": 0.0},
    "heterogeneous": {"speed_factor_range": (1.0, 1.0), "period_max_ticks": None},
}
"""Per formation track, the config fields that turn its lever off (the nominal task the lever is put on: for
hidden, every drawn field at its nominal value). The strongest rule's IQM there shows what the lever itself takes
away. Resilience has none: without its faults there is nothing to recover from."""


class BlindPolicy:
    """A policy that sees its first observation and zeros after it: ``inner`` acts open loop.

    Parameters
    ----------
    inner : Policy
        Any policy with SB3's ``predict``.
    """

    def __init__(self, inner: Any) -> None:
        if not callable(getattr(inner, "predict", None)):
            raise ValueError(f"BlindPolicy wraps a policy with predict(), got {inner!r}")
        self.inner = inner

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """``observation`` (M, obs_dim) on the rollout's first call (``episode_start`` all True), zeros after."""
        obs = np.asarray(observation)
        first = episode_start is not None and bool(np.all(episode_start))
        return self.inner.predict(obs if first else np.zeros_like(obs), state, episode_start, deterministic)


def with_kwargs(name: str, **kwargs: Any) -> Callable[[Any], Any]:
    """A factory ``policy(config)``: the registered rule ``name`` with ``kwargs`` on top of its registered ones."""
    from swarm_env.policies import make_policy

    def factory(config: Any) -> Any:
        return make_policy(name, config, **kwargs)

    return factory


def blind(name: str, **kwargs: Any) -> Callable[[Any], BlindPolicy]:
    """A factory ``policy(config)``: the registered rule ``name`` (with ``kwargs``), built from the config's public
    view, blind."""
    from swarm_env.policies import make_policy

    def factory(config: Any) -> BlindPolicy:
        return BlindPolicy(make_policy(name, config, **kwargs))

    return factory


def rest_oracle(config: Any) -> Any:
    """The oracle in rest mode for ``config`` (a full-information policy: it gets the whole config)."""
    from swarm_env.baselines.oracle import OraclePolicy

    return OraclePolicy(config, rest=True)


def _run(policy: Any, scenario: str, episodes: int | None, workers: int,
         overrides: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """``evaluate_scenario``'s IQM and fail rate; None when the policy's factory refuses the layout."""
    from swarm_env.evaluation.suites import evaluate_scenario

    try:
        if not isinstance(policy, str):  # a factory's refusal shows when it is built
            from swarm_env.evaluation.scenarios import get_scenario

            for _, cfg in get_scenario(scenario).configs(**(overrides or {})):
                policy(cfg)
        out = evaluate_scenario(policy, scenario, episodes=episodes, workers=workers if isinstance(policy, str) else 1,
                                overrides=overrides)
    except ValueError as err:
        if ("window" in str(err) and "k_hops" in str(err)) or "unexpected keyword" in str(err):
            return None  # a window wider than the layout, or a rule without the swept parameter
        raise
    return {"iqm": out["iqm"], "fail_rate": out["fail_rate"], "tasks": out["tasks"]}


def search_track(track: str, policies: Sequence[str], episodes: int | None, workers: int,
                 log: Callable[[str], None], deadbands: Sequence[float] = ()) -> dict[str, Any]:
    """Every rule (and each with every deadband of ``deadbands``), the strongest one blind and with the lever off,
    and the rest oracle on ``track``'s train scenario (one ID per track)."""
    from swarm_env.evaluation.scenarios import track_scenarios

    (scenario,) = [s.id for s in track_scenarios(VERSION, "train", track)]
    rules: dict[str, dict[str, Any]] = {}
    refused: list[str] = []
    runs: list[tuple[str, str, dict[str, Any]]] = [(p, p, {}) for p in policies]
    runs += [(f"{p}[deadband={d:g}]", p, {"deadband": d}) for p in policies for d in deadbands]
    specs = {label: (name, kw) for label, name, kw in runs}
    for label, name, kw in runs:
        t0 = time.perf_counter()
        res = _run(with_kwargs(name, **kw) if kw else name, scenario, episodes, workers)
        if res is None and kw:
            log(f"  {track}: {label} does not run (no such parameter, or the layout)")
            continue
        if res is None:
            refused.append(name)
            log(f"  {track}: {name} refuses the layout")
            continue
        rules[label] = res
        log(f"  {track}: {label} IQM {res['iqm']:.3f} fail {res['fail_rate']:.2f} ({time.perf_counter() - t0:.0f} s)")
    row: dict[str, Any] = {"track": track, "scenario": scenario, "rules": rules, "refused": refused}
    if rules:
        best = max(rules, key=lambda p: (rules[p]["iqm"], p))
        row |= {"strongest": best, "iqm": rules[best]["iqm"], "fail_rate": rules[best]["fail_rate"]}
        name, kw = specs[best]
        b = _run(blind(name, **kw), scenario, episodes, 1)
        row["blind_iqm"] = None if b is None else b["iqm"]
        log(f"  {track}: {best} blind IQM {row['blind_iqm']}")
        sighted = with_kwargs(name, **kw) if kw else name
        off = _run(sighted, scenario, episodes, workers, LEVER_OFF[track]) if track in LEVER_OFF else None
        row["lever_off_iqm"] = None if off is None else off["iqm"]
        log(f"  {track}: {best} with the lever off IQM {row['lever_off_iqm']}")
    o = _run(rest_oracle, scenario, episodes, 1)
    assert o is not None
    row |= {"oracle_iqm": o["iqm"], "oracle_fail_rate": o["fail_rate"], "oracle_tasks": o["tasks"]}
    log(f"  {track}: oracle (rest) IQM {o['iqm']:.3f} fail {o['fail_rate']:.2f}")
    return row


def markdown(rows: Sequence[dict[str, Any]], episodes: int | None) -> str:
    """The search table and every rule's IQM, as Markdown."""
    eps = "the train split's episodes" if episodes is None else f"{episodes} episodes per variant"
    lines = [f"Suite v{VERSION}, train split, {eps}:", "",
             "| track | strongest rule | IQM | fail rate | blind IQM | lever off IQM | oracle (rest) IQM | "
             f"oracle fail rate | headroom (<= {HEADROOM_IQM:g}) | blind below by > {BLIND_MARGIN:g} |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        if "strongest" not in r:
            lines.append(f"| {r['track']} | (every rule refuses) | - | - | - | - | {r['oracle_iqm']:.3f} | "
                         f"{r['oracle_fail_rate']:.2f} | - | - |")
            continue
        b, off = r["blind_iqm"], r["lever_off_iqm"]
        lines.append(f"| {r['track']} | {r['strongest']} | {r['iqm']:.3f} | {r['fail_rate']:.2f} | "
                     f"{'-' if b is None else f'{b:.3f}'} | {'-' if off is None else f'{off:.3f}'} | "
                     f"{r['oracle_iqm']:.3f} | {r['oracle_fail_rate']:.2f} | "
                     f"{'yes' if r['iqm'] <= HEADROOM_IQM else 'no'} | "
                     f"{'-' if b is None else ('yes' if r['iqm'] - b > BLIND_MARGIN else 'no')} |")
    n = sum("strongest" in r and r["iqm"] <= HEADROOM_IQM for r in rows)
    lines += ["", f"tracks with headroom: {n} of {len(rows)}", "", "Every rule's IQM (refuses: its window is wider "
              "than the layout's k_hops + 1):", ""]
    names = sorted({p for r in rows for p in r["rules"]} | {p for r in rows for p in r["refused"]})
    if not names:
        return "\n".join(lines) + "\n"
    lines += ["| rule | " + " | ".join(r["track"] for r in rows) + " |", "|---|" + "---:|" * len(rows)]
    for p in names:
        cells = ["refuses" if p in r["refused"] else f"{r['rules'][p]['iqm']:.3f}" if p in r["rules"] else "-"
                 for r in rows]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from swarm_env.evaluation.versions import discover
    from swarm_env.policies import scripted_local_policies

    (version,) = [v for v in discover() if v.number == VERSION]
    local = scripted_local_policies()
    p = argparse.ArgumentParser(prog="python -m studies.v3_search", description=(__doc__ or "").split("\n")[0])
    p.add_argument("--tracks", nargs="+", choices=list(version.tracks), default=list(version.tracks),
                   help="the tracks to search (default: every v3 track)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per variant (default: the train split's)")
    p.add_argument("--policies", nargs="+", default=local,
                   help="the scripted local rules to run (default: every registered one)")
    p.add_argument("--deadbands", nargs="*", type=float, default=[],
                   help="also run every rule that has a deadband with each of these (local mean gaps), e.g. 0.02 "
                        "0.05: the rest a formation asks for rewards stopping near the target")
    p.add_argument("--workers", type=int, default=1, help="worker processes for the registered rules")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = p.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        p.error("--episodes must be a positive integer")
    unknown = sorted(set(args.policies) - set(local))
    if unknown:
        p.error(f"not registered scripted local rules: {', '.join(unknown)}; choose from {', '.join(local)}")
    if args.json:
        from swarm_env.io import check_writable_file

        check_writable_file(args.json, "--json")
    warnings.simplefilter("ignore")
    np.seterr(all="ignore")

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    if any(not (0.0 <= d <= 10.0) for d in args.deadbands):
        p.error("--deadbands are multiples of the local mean gap in [0, 10]")
    rows = [search_track(t, args.policies, args.episodes, args.workers, log, args.deadbands) for t in args.tracks]
    print(markdown(rows, args.episodes))
    if args.json:
        from swarm_env.io import atomic_write_json

        atomic_write_json(args.json, {"version": VERSION, "split": "train", "episodes": args.episodes,
                                      "deadbands": args.deadbands, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
