"""Form the structure with a policy, then carry the body to a target: one episode per seed, summarised.

    python -m studies.transport                       # the table quoted in docs/physics.md
    python -m studies.transport --crash 2 3           # crash robot 3 two seconds after gripping

Each row is one ``swarm_env.physics.transport.run_transport`` episode on the pymunk backend.
"""

from __future__ import annotations

import argparse
import math
import warnings
from typing import Any

import numpy as np

from swarm_env.physics.transport import run_transport


def main(argv: list[str] | None = None) -> None:
    """One episode per seed, summarised (the numbers in docs/physics.md)."""
    parser = argparse.ArgumentParser(description="Form the structure with a policy, then carry the body to a target.")
    parser.add_argument("--body", default="square")
    parser.add_argument("--n", type=int, default=8, help="robots")
    parser.add_argument("--delta", type=float, default=0.4, help="goal slack delta, rad")
    parser.add_argument("--policy", default="alg2")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--target", type=float, nargs=2, default=(1.0, 0.5), metavar=("X", "Y"))
    parser.add_argument("--crash", type=float, nargs=2, action="append", default=None, metavar=("AFTER_S", "ROBOT"),
                        help="crash ROBOT AFTER_S seconds after gripping (repeatable)")
    args = parser.parse_args(argv)
    events = [(t, "crash", int(i)) for t, i in (args.crash or [])]
    print(f"{args.body}, n = {args.n}, delta = {args.delta}, policy {args.policy}, target {tuple(args.target)}, "
          f"crashes {events or 'none'}")
    print(f"{'seed':>4} {'formed s':>8} {'carry s':>8} {'success':>7} {'tipped':>6} {'max share':>9} "
          f"{'grippers':>8} {'max |sum f - W| N':>17}")
    for seed in range(args.seeds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_transport(n_robots=args.n, body=args.body, delta_rad=args.delta, policy=args.policy, seed=seed,
                              target_m=args.target, transport_events=events)
        ok = ~r["tipped_per_tick"]
        err = float(np.abs(np.nansum(r["loads_n"][ok], axis=1) - r["weight_n"]).max()) if ok.any() else math.nan

        def f(v: Any) -> str:
            return "-" if v is None else f"{v:.1f}"

        share = "-" if r["max_load_share"] is None else f"{r['max_load_share']:.3f}"
        grips = f"{r['n_grippers_start']}->{r['n_grippers'][-1] if len(r['n_grippers']) else '-'}"
        print(f"{seed:>4} {f(r['time_to_form_s']):>8} {f(r['transport_time_s']):>8} {r['success']!s:>7} "
              f"{r['tipped']!s:>6} {share:>9} {grips:>8} {err:>17.1e}")


if __name__ == "__main__":
    main()
