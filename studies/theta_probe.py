"""The probe behind the v2 resilience track's theta: docs/benchmark.md, section 9.

    python -m studies.theta_probe [--episodes 8] 1.6 1.8 2.0 2.2

For each theta (a multiple of the ideal gap 2*pi/n), the v2 resilience train split's two variants rebuilt with that
theta, and the v2 resilience score (safe time over the oracle's on the same seed) of alg2, midpoint, alg1 and the
form-then-freeze adversary (``swarm_env.baselines.adversaries.FormThenFreeze``): IQM and the share of episodes that
end outside S(theta). Only the train split's seeds are used.
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from collections.abc import Sequence

from swarm_env.baselines.adversaries import FormThenFreeze
from swarm_env.evaluation import scenarios, suites
from swarm_env.evaluation.versions import v2

TRAIN = [(16, 0.02, 0.01, 0.03, 20.0, 2), (24, 0.03, 0.01, 0.04, 30.0, 3)]  # resilience-train-v2's variants


def probe(theta_x_ideal: float, episodes: int) -> dict[str, tuple[float, float]]:
    """{policy: (IQM, fail rate)} on the train split rebuilt with ``theta_x_ideal``."""
    knobs = {**v2.KNOBS["resilience"], "theta_x_ideal": theta_x_ideal}
    variants = tuple(v2.resilience(*v, knobs=knobs) for v in TRAIN)
    sc = dataclasses.replace(scenarios.get_scenario("resilience-train-v2"), name=f"probe-theta{theta_x_ideal:g}",
                             variants=variants)
    scenarios.SCENARIOS[sc.id] = sc
    train = suites.SUITES["v2-train"]
    suites.SUITES["v2-train"] = dataclasses.replace(train, scenarios=train.scenarios + ((sc.id, episodes),))
    try:
        out = {}
        for p in ("alg2", "midpoint", "alg1", "form-then-freeze"):
            pol = FormThenFreeze(sc.configs()[0][1]) if p == "form-then-freeze" else p
            r = suites.evaluate_scenario(pol, sc.id, episodes=episodes)
            out[p] = (r["iqm"], r["fail_rate"])
        return out
    finally:
        suites.SUITES["v2-train"] = train
        del scenarios.SCENARIOS[sc.id]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.theta_probe", description=__doc__.split("\n\n")[0])
    p.add_argument("thetas", nargs="+", type=float, help="theta as a multiple of the ideal gap")
    p.add_argument("--episodes", type=int, default=8, help="episodes per variant")
    args = p.parse_args(argv)
    warnings.filterwarnings("ignore")
    print("| theta / ideal gap | " + " | ".join(("alg2", "midpoint", "alg1", "form-then-freeze")) + " |")
    print("|---:|---|---|---|---|")
    for t in args.thetas:
        r = probe(t, args.episodes)
        print(f"| {t:g} | " + " | ".join(f"{iqm:.3f} (fails {f:.0%})" for iqm, f in r.values()) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
