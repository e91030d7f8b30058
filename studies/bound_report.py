"""How tight the clock-aware bound is, and how it moved the v0 figures: the numbers quoted in docs/benchmark.md.

    python -m studies.bound_report [--episodes 20] [--workers 2]

1. The oracle against the clock-aware bound on every v0 formation scenario without faults: median and largest
   time / bound, the share of episodes that reach G exactly at the bound's tick, and the share of the oracle's
   moving robot-ticks that the order rule held back (the robot moved less than its command and its speed limit
   allowed), which is what keeps it above the bound on a dense ring.
2. The v0 quick suite's median time / bound per policy against the clock-free bound (what v0 reported) and the
   clock-aware one (what records report now); times to goal are unchanged.

``--path-motion integrated --scenarios polygons-v0 bodies-train-v1`` runs part 1 alone on those scenarios with the
motion that follows the path's speed limit within a tick instead of the motion they pin (``EnvConfig.path_motion``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from swarm_env.config import PATH_MOTIONS
from swarm_env.core import Core
from swarm_env.dynamics import path_advance
from swarm_env.evaluation.harness import evaluate, run_episodes
from swarm_env.evaluation.scenarios import get_scenario
from swarm_env.evaluation.suites import suite

FORMATION_V0 = ("paper-n3-v0", "paper-n10-v0", "paper-n20-v0", "paper-n39-v0", "polygons-v0", "realism-v0",
                "large-v0")
QUICK_POLICIES = ("alg1", "alg2", "midpoint", "oracle")


@numba.njit(cache=True)
def _free_motion(angle, want, dt, v_angle, v_normal, v_h, omega):
    """(B, N) how far each robot's ``want`` speed takes it in a tick on the path alone (integrated motion)."""
    out = np.zeros(angle.shape)
    for b in range(angle.shape[0]):
        for i in range(angle.shape[1]):
            out[b, i] = path_advance(angle[b, i], want[b, i], dt, v_angle, v_normal, v_h, omega)
    return out


def oracle_rows(episodes: int, scenarios: Sequence[str] = FORMATION_V0, path_motion: str | None = None,
                ) -> list[dict[str, Any]]:
    """Part 1 (see the module docstring), one row per scenario variant; ``path_motion`` overrides the scenarios'."""
    rows = []
    for sid in scenarios:
        sc = get_scenario(sid)
        eps = min(episodes, sc.episodes)
        extra = {} if path_motion is None else {"path_motion": path_motion}
        for k, (label, cfg) in enumerate(sc.configs(**extra)):
            held = [0, 0]  # held-back robot-ticks, moving robot-ticks
            last: dict[str, np.ndarray] = {}
            du = np.inf if cfg.max_accel_radps2 is None else cfg.max_accel_radps2 * cfg.tick_s

            def tick(core: Core, held: list[int] = held, last: dict = last, du: float = du) -> None:
                # What the robot would have moved without neighbours: its command, ramped from its last speed
                # and capped by the path's limit at its start-of-tick angle (the step kernel's order of clips).
                prev_speed = last.get("speed", np.zeros_like(core.speed_radps))
                prev_angle = last.get("angle", core.angle_rad)
                cmd = core.cmd_radps
                want = np.clip(cmd, prev_speed - du, prev_speed + du)
                body, omega = core.body, core.config.max_speed_mps
                if core.integrated_motion:  # the limit followed along the path
                    cap = np.abs(_free_motion(prev_angle, want, core.config.tick_s, body.path_vertex_angle,
                                              body.path_normal_angle, body.path_h_m, omega)) / core.config.tick_s
                else:  # the start-of-tick limit
                    cap = np.minimum(np.abs(want), body.speed_limit_radps(prev_angle, omega))
                moving = core.live & (cap > 1e-9)
                held[0] += int(np.sum(moving & (np.abs(core.speed_radps) < cap * (1 - 1e-6))))
                held[1] += int(np.sum(moving))
                last["speed"], last["angle"] = core.speed_radps.copy(), core.angle_rad.copy()

            seeds = sc.seeds(eps)[k * eps : (k + 1) * eps]
            recs = run_episodes("oracle", cfg, seeds, on_tick=tick)
            ratio = np.array([r["time_to_goal_over_lower_bound"] or (1.0 if r["reached_goal"] else np.inf)
                              for r in recs])
            rows.append({"scenario": sid, "variant": label, "episodes": len(recs),
                         "median": float(np.median(ratio)), "max": float(np.max(ratio)),
                         "at_bound": float(np.mean(np.abs(ratio - 1) < 1e-9)),
                         "held_back": held[0] / max(held[1], 1),
                         "bound_median_s": float(np.median([r["lower_bound_s"] for r in recs]))})
    return rows


def quick_rows(workers: int) -> list[dict[str, Any]]:
    """Part 2 (see the module docstring), one row per (scenario, policy)."""
    rows = []
    for sc, eps in suite("quick"):
        for p in QUICK_POLICIES:
            recs = [r for r in evaluate(p, sc, episodes=eps, workers=workers, progress=False) if r["reached_goal"]]
            aware = [r["time_to_goal_s"] / r["lower_bound_s"] for r in recs if r["lower_bound_s"]]
            free = [r["time_to_goal_s"] / r["lower_bound_clock_free_s"] for r in recs if r["lower_bound_clock_free_s"]]
            rows.append({"scenario": sc.id, "policy": p, "clock_free": float(np.median(free)) if free else None,
                         "clock_aware": float(np.median(aware)) if aware else None})
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="episodes per variant for part 1 (default 20)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes for part 2")
    ap.add_argument("--scenarios", nargs="+", default=list(FORMATION_V0),
                    help="scenario ids for part 1 (default: every v0 formation scenario without faults)")
    ap.add_argument("--path-motion", choices=PATH_MOTIONS, default=None,
                    help="run part 1 alone with this motion instead of the one the scenarios pin")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        raise SystemExit("--episodes and --workers must be >= 1")
    motion = "" if args.path_motion is None else f", path_motion={args.path_motion}"
    print(f"1. oracle vs the clock-aware bound ({' '.join(args.scenarios)}{motion})")
    print(f"{'scenario':<20}{'variant':<12}{'eps':>4}{'median t/b':>12}{'max t/b':>9}{'at bound':>10}"
          f"{'held back':>11}{'bound (s)':>11}")
    for r in oracle_rows(args.episodes, args.scenarios, args.path_motion):
        print(f"{r['scenario']:<20}{r['variant']:<12}{r['episodes']:>4}{r['median']:>12.3f}{r['max']:>9.3f}"
              f"{r['at_bound']:>10.0%}{r['held_back']:>11.1%}{r['bound_median_s']:>11.2f}")
    if args.path_motion is not None:
        return 0
    print("\n2. v0 quick suite: median time / bound against the clock-free (v0) and the clock-aware bound")
    print(f"{'scenario':<16}{'policy':<10}{'clock-free':>12}{'clock-aware':>13}{'change':>9}")
    for r in quick_rows(args.workers):
        cf, ca = r["clock_free"], r["clock_aware"]
        change = f"{ca / cf - 1:+.0%}" if cf and ca else "-"
        print(f"{r['scenario']:<16}{r['policy']:<10}{cf or float('nan'):>12.2f}{ca or float('nan'):>13.2f}"
              f"{change:>9}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
