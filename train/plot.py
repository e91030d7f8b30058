"""The learning curve of a training run: task metrics against wall-clock time, read from its TensorBoard logs.

    python -m swarm_env.train.plot RUN_DIR [--out docs/learning_curve.png] [--no-baselines]

RUN_DIR is a folder written by ``python -m swarm_env.train.ppo`` (it holds ``tb/events.out.tfevents.*`` and
``args.json``).
Plots, for every evaluation scenario, the success rate (reached G(delta)) and the median time to goal against the
wall-clock time since the start of training, with Algorithm 2 and the midpoint rule on the same seeds as dashed
lines (unless ``--no-baselines``). Uses matplotlib's Agg backend: no display needed.

A run evaluated on benchmark-v1 train splits (``[[eval]]`` entries naming ``<track>-train-v1``) gets one PNG per
track instead, ``--out`` with ``{track}`` in its name (default ``docs/learning_curve_{track}.png``): the track's IQM
score against wall-clock time, with the best registered scripted local policy (``scripted-local`` tag) and the
oracle on the same episodes as lines.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from swarm_env.io import atomic_savefig


def read_scalars(run_dir: Path) -> dict[str, list[tuple[float, int, float]]]:
    """Every scalar tag of the run's TensorBoard logs -> [(wall_time, step, value)]."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted((run_dir / "tb").glob("events.out.tfevents.*"))
    if not files:
        raise ValueError(f"{run_dir}/tb holds no TensorBoard event file; give a folder written by train.ppo")
    out: dict[str, list[tuple[float, int, float]]] = {}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.wall_time, e.step, e.value) for e in acc.Scalars(tag))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_env.train.plot", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", help="a run folder written by python -m swarm_env.train.ppo")
    p.add_argument("--out", help="the PNG to write (default docs/learning_curve.png; a v1 run: "
                   "docs/learning_curve_{track}.png, one per track)")
    p.add_argument("--no-baselines", action="store_true", help="do not draw Algorithm 2 and midpoint on the seeds")
    p.add_argument("--rules", default="", help="scored runs: the scripted local rules to draw, comma-separated "
                   "(default: every registered one)")
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(args.run_dir)
    scalars = read_scalars(run_dir)
    run_args = json.loads((run_dir / "args.json").read_text())
    scen = [e["name"] for e in run_args["eval"]]
    wall = scalars.get("time/wall_s")
    if not wall:
        raise ValueError(f"{run_dir}: no evaluation was logged (time/wall_s); was eval_every_steps 0?")
    # The evaluation callback records time/wall_s with the eval metrics; pair them by step.
    wall_by_step = {s: v for _, s, v in wall}
    if any(f"eval/{name}/score_iqm" in scalars for name in scen):
        rules = [r for r in args.rules.split(",") if r.strip()] or None
        return plot_tracks(run_dir, run_args, scalars, wall_by_step, args.out or "docs/learning_curve_{track}.png",
                           baselines=not args.no_baselines, rules=rules)
    args.out = args.out or "docs/learning_curve.png"

    refs: dict[str, dict[str, dict[str, float]]] = {}
    if not args.no_baselines:
        import swarm_env
        from swarm_env.train.evaluate import eval_configs, evaluate

        seeds = list(range(run_args["eval_seed"], run_args["eval_seed"] + run_args["eval_episodes"]))
        for scen_name, cfg in eval_configs(run_args["eval"]).items():
            refs[scen_name] = {}
            for name in ("alg2", "midpoint"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    refs[scen_name][name] = evaluate(swarm_env.make_policy(name, cfg), cfg, seeds)

    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, name in enumerate(scen):
        c = colors[k % len(colors)]
        for ax, metric in zip(axes, ("success_rate", "time_to_goal_median_all_s")):
            # runs logged before the rename have the median of all episodes as time_to_goal_median_s
            old = metric.replace("_all_s", "_s")
            logged = scalars.get(f"eval/{name}/{metric}") or scalars.get(f"eval/{name}/{old}", [])
            pts = sorted((wall_by_step[s], v) for _, s, v in logged if s in wall_by_step)
            if not pts:
                continue
            xs = [x / 60.0 for x, _ in pts]
            ys = [v if v < 999 else math.nan for _, v in pts]  # inf (half the episodes failed) is logged as 1e3
            ax.plot(xs, ys, "-o", color=c, ms=3, label=f"ppo {name}")
            for ref, style in (("midpoint", "--"), ("alg2", ":")):
                if name in refs:
                    v = refs[name][ref][metric]
                    if math.isfinite(v):
                        ax.axhline(v, color=c, ls=style, lw=1, label=f"{ref} {name}")
    axes[0].set_ylabel("success rate (reached G(0.2))")
    axes[0].set_ylim(-0.02, 1.02)
    axes[1].set_ylabel("median time to goal (s)")
    axes[1].set_xlabel("wall-clock training time (min)")
    axes[1].set_ylim(bottom=0)
    steps = max(s for _, s, _ in wall)
    fig.suptitle(
        f"PPO on swarm_env: {run_dir.name}\n{steps:,} agent-steps; evaluation on {run_args['eval_episodes']} fixed "
        "seeds (dashed: midpoint, dotted: Algorithm 2)",
        fontsize=9,
    )
    axes[0].legend(fontsize=7, ncol=3, loc="lower right")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_savefig(fig, out, dpi=110)
    print(f"wrote {out}")
    return 0


def scripted_local_policies() -> list[str]:
    """The registered scripted rules on the local observation (the boards' reference for learned local policies)."""
    from swarm_env.policies import registered_policies

    return [spec.name for spec in registered_policies() if spec.scripted_local]


def plot_tracks(
    run_dir: Path, run_args: dict, scalars: dict, wall_by_step: dict, out: str, baselines: bool = True,
    rules: Sequence[str] | None = None,
) -> int:
    """One PNG per v1 track of the run's evaluation: IQM score against wall-clock time (see the module docstring).
    The rules and the oracle run on the entry's own episodes (its ``episodes``, if it names fewer than the
    scenario's); ``rules`` limits the scripted rules drawn."""
    import matplotlib.pyplot as plt

    from swarm_env.train.evaluate import evaluate_scenario

    if "{track}" not in out:
        raise ValueError(f"--out {out!r}: a v1 run writes one PNG per track, so the name needs '{{track}}'")
    for entry in run_args["eval"]:
        name, sid = entry["name"], entry.get("scenario")
        pts = sorted((wall_by_step[s], v) for _, s, v in scalars.get(f"eval/{name}/score_iqm", []) if s in wall_by_step)
        if not pts or sid is None:
            continue
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot([x / 60.0 for x, _ in pts], [v for _, v in pts], "-o", ms=3, label="ppo (deterministic)")
        if baselines:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                eps = entry.get("episodes")
                scripted = {p: evaluate_scenario(p, sid, eps)["score_iqm"] for p in rules or scripted_local_policies()}
                oracle = evaluate_scenario("oracle", sid, eps)["score_iqm"]
            best = max(scripted, key=lambda p: scripted[p])
            ax.axhline(scripted[best], color="C1", ls="--", label=f"best scripted local ({best}) {scripted[best]:.2f}")
            ax.axhline(oracle, color="C2", ls=":", label=f"oracle {oracle:.2f}")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("wall-clock training time (min)")
        ax.set_ylabel("IQM score (1: the clock-aware bound)")
        ax.set_title(f"{name}: {sid}, train split (its own seeds)\n{run_dir.name}", fontsize=9)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        path = Path(out.format(track=name))
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_savefig(fig, path, dpi=110)
        plt.close(fig)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
