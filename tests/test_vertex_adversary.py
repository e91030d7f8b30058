"""A full-state adversary that uses the path's corners never beats the lower bound of the core's own motion.

Where the speed limit omega * h / d**2 drops at a vertex (0.0949 to 0.0209 rad/s on the 5:1 rectangle), a motion
that holds the start-of-tick limit for the whole tick (``path_motion="euler"``) lets a robot wait just before the
vertex and then step past it at the old edge's limit. The adversary below plans with the exact reachable sets of
the motion it runs on, corners included: per robot, the farthest angle after k ticks, where each tick it may stop
anywhere its one-tick step reaches, in particular just before a vertex (``Reach``). It finds the least tick at which
a goal configuration lies in every robot's reachable interval, aims at that configuration (with the widest
separation reachable by then, as the oracle does) and drives each robot along a path that keeps the target in reach,
waiting before a vertex where that reaches farther.

On the integrated motion (the default) it never beats the episode's bound; on the euler motion it does, which shows
the test can fail.
"""

from __future__ import annotations

import bisect
import math
import sys

import numpy as np
import pytest

from swarm_env.config import EnvConfig
from swarm_env.dynamics import path_advance
from swarm_env.evaluation.harness import run_episodes
from swarm_env.lower_bound import _feasible_c_interval, _Problem
from swarm_env.metrics import EPS_RAD
from swarm_env.snapshot import StateSnapshot

TWO_PI = 2.0 * math.pi
EPS = 1e-9  # how far before a vertex the adversary stops (radians)
sys.setrecursionlimit(max(sys.getrecursionlimit(), 20_000))  # Reach.far recurses through the corners


class Reach:
    """The farthest a robot gets in k ticks of a config's motion at full command, with every corner wait allowed.

    ``step(x, sign)``: where one tick at full command in direction ``sign`` takes a robot at unwrapped angle x.
    Within a tick a robot may stop anywhere between x and ``step(x)``; the farthest angle after k ticks is
    ``far(k, x)``, the largest over those stops of ``far(k - 1, stop)``. On one edge ``far`` grows with the start
    (by induction, given a step that grows with x on an edge), so the best stops are the full step and, for every
    vertex it passes, the last angle before the vertex (the first one when going backwards, where the limit is the
    edge's ahead). Values at the vertices are memoised.
    """

    def __init__(self, cfg: EnvConfig) -> None:
        body = cfg.body_geometry
        self.body = body
        self.tau = cfg.tau_radps
        self.dt = cfg.tick_s
        self.omega = cfg.max_speed_mps
        self.integrated = cfg.path_motion == "integrated"
        self.v = [float(v) for v in body.path_vertex_angle]
        self.a = [float(v) for v in body.path_normal_angle]
        self.h = [float(v) for v in body.path_h_m]
        self.vs = sorted(v + TWO_PI * t for t in range(-2, 4) for v in self.v)  # vertices over several turns
        self.memo: dict[tuple[int, float, int], float] = {}

    def step(self, x: float, sign: int, w: float | None = None) -> float:
        """One tick from x at command ``sign * w`` (full by default): the core's motion for this config."""
        w = self.tau if w is None else w
        phi = x % TWO_PI
        if self.integrated:
            b = self.body
            return x + path_advance(phi, sign * w, self.dt, b.path_vertex_angle, b.path_normal_angle, b.path_h_m,
                                    self.omega)
        k = bisect.bisect_right(self.v, phi) - 1  # the kernel's sector_of (-1: the last sector, which wraps)
        cs = math.cos(phi - self.a[k])
        lim = self.omega * cs * cs / self.h[k]
        return x + sign * min(w, self.tau, lim) * self.dt

    def corners(self, x: float, y: float, sign: int) -> list[float]:
        """The stops by the vertices passed between x and y (y beyond x in direction ``sign``)."""
        if sign > 0:
            i = bisect.bisect_right(self.vs, x + EPS)
            j = bisect.bisect_right(self.vs, y)
            return [v - EPS for v in self.vs[i:j]]
        i = bisect.bisect_left(self.vs, y)
        j = bisect.bisect_left(self.vs, x)
        return self.vs[i:j]

    def far(self, k: int, x: float, sign: int) -> float:
        best = -math.inf
        for left in range(k, 0, -1):
            y = self.step(x, sign)
            for c in self.corners(x, y, sign):
                best = max(best, sign * self.far_from_corner(left - 1, c, sign))
            x = y
        return sign * max(best, sign * x)

    def far_from_corner(self, k: int, c: float, sign: int) -> float:
        turn = math.floor(c / TWO_PI) * TWO_PI
        key = (sign, round(c - turn, 12), k)
        if key not in self.memo:
            self.memo[key] = self.far(k, c - turn, sign) - (c - turn)
        return c + self.memo[key]

    def best_stop(self, x: float, q: float, ticks: int) -> float:
        """Where to stop this tick on the way from x to q with ``ticks`` ticks left (this one included)."""
        sign = 1 if q > x else -1
        y = self.step(x, sign)
        if sign * (y - q) >= 0:
            return q  # within this tick's reach
        cands = self.corners(x, y, sign)
        if not cands:
            return y  # on one edge: the farthest stop reaches farthest later
        return max([y, *cands], key=lambda c: (sign * self.far(ticks - 1, c, sign), sign * c))

    def command(self, x: float, y: float) -> float:
        """The command (rad/s) that takes a robot at x to y in one tick."""
        sign = 1 if y > x else -1
        if not self.integrated:
            return (y - x) / self.dt
        if y == self.step(x, sign):
            return sign * self.tau
        lo, hi = 0.0, self.tau  # bisection: the step grows with the command
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if sign * (self.step(x, sign, mid) - y) < 0:
                lo = mid
            else:
                hi = mid
        return sign * hi


class CornerAdversary:
    """A privileged policy (it plans on the state snapshot); every robot plans every tick (``period_ticks=1``). See
    the module docstring."""

    privileged = True

    def __init__(self, config: EnvConfig, reach: Reach) -> None:
        self.config = config
        self.reach = reach

    def observe_state(self, state: StateSnapshot) -> None:
        if state.first:
            self.plans: list[tuple[int, np.ndarray] | None] = [None] * state.B
            self.last = state.angle_rad.copy()
            self.pos = state.angle_rad.copy()
        self.core = state

    def _plan(self, b: int) -> tuple[int, np.ndarray]:
        core, r = self.core, self.reach
        cfg = core.config
        p = core.angle_rad[b].copy()
        n = p.size
        order = np.argsort(p)
        ps = p[order]
        prob = _Problem.build(ps, max(cfg.delta_rad - EPS_RAD, 0.0), core.travel, core.min_sep_rad, 1e-9)
        def intervals(k: int) -> tuple[np.ndarray, np.ndarray]:
            return np.array([r.far(k, x, -1) for x in ps]), np.array([r.far(k, x, +1) for x in ps])

        def ok(k: int) -> bool:
            return _feasible_c_interval(*intervals(k), prob.sep, prob.gap_max) is not None

        # The reachable intervals grow with k (a robot may stop): bisect for the least feasible tick.
        lo, k = 0, cfg.max_ticks
        if not ok(k):
            return k, p
        while k - lo > 1:
            mid = (lo + k) // 2
            lo, k = (lo, mid) if ok(mid) else (mid, k)
        a, hi = intervals(k)
        room = core.min_sep_rad + 2.0 * core.tau_radps * cfg.tick_s
        sep = prob.widest_sep(a, hi, min(room, TWO_PI / n))
        q = np.empty(n)
        q[order] = prob.targets(a, hi, sep)
        return k, q

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        core, r = self.core, self.reach
        step = np.mod(core.angle_rad - self.last + math.pi, TWO_PI) - math.pi
        self.pos += step
        self.last = core.angle_rad.copy()
        out = np.zeros(core.angle_rad.shape)
        for b in range(core.B):
            if core.tick[b] == 0 or self.plans[b] is None:
                self.pos[b] = core.angle_rad[b]
                self.plans[b] = self._plan(b)
            k, q = self.plans[b]
            left = max(int(k - core.tick[b]), 1)
            for i in range(core.N):
                x = self.pos[b, i]
                if abs(q[i] - x) < 1e-12:
                    continue
                out[b, i] = r.command(x, r.best_stop(x, q[i], left)) / core.tau_radps
        return np.clip(out, -1.0, 1.0).reshape(-1), state


def run_adversary(motion: str, ns=(4, 6, 8, 10), seeds=range(100, 124)) -> list[dict]:
    """The adversary's records on 3:1 and 5:1 rectangles, every robot planning every tick."""
    recs = []
    for aspect in (3.0, 5.0):
        for n in ns:
            cfg = EnvConfig(n_robots=n, body="rectangle", body_aspect=aspect, period_ticks=1, path_motion=motion,
                            delta_rad=0.03 * TWO_PI / n, episode_s=40.0)
            out = run_episodes(CornerAdversary(cfg, Reach(cfg)), cfg, list(seeds))
            recs += [{**rec, "aspect": aspect} for rec in out]
    return recs


def beaten(recs: list[dict]) -> list[dict]:
    return [r for r in recs if r["reached_goal"] and r["time_to_goal_s"] < r["lower_bound_s"] - 1e-9]


def formed_beaten(recs: list[dict]) -> list[dict]:
    """Records formed (at rest in G, held to the end) sooner than the formation bound."""
    return [r for r in recs if r["formed_at_s"] is not None and r["formed_at_s"] < r["formed_bound_s"] - 1e-9]


@pytest.mark.expensive
def test_the_corner_adversary_never_beats_the_bound_of_the_integrated_motion():
    recs = run_adversary("integrated")
    assert len(recs) == 192 and not beaten(recs) and not formed_beaten(recs)
    # A serious adversary: it reaches the goal everywhere, mostly at the bound itself.
    ratio = np.array([r["time_to_goal_over_lower_bound"] for r in recs if r["lower_bound_s"]])
    assert all(r["reached_goal"] for r in recs) and np.median(ratio) <= 1.02


@pytest.mark.expensive
def test_the_corner_adversary_beats_the_bound_of_the_euler_motion():
    """The same adversary on the start-of-tick motion: it waits before the vertices and beats that motion's bound
    (the test above can fail)."""
    assert beaten(run_adversary("euler"))


def test_the_corner_adversary_small():
    """A fast version of the two tests above (one seed range, two sizes): the same verdicts."""
    ns, seeds = (4, 6), range(100, 106)
    assert not beaten(run_adversary("integrated", ns, seeds))
    assert beaten(run_adversary("euler", ns, seeds))


def test_the_corner_adversary_never_forms_before_the_formation_bound_of_the_integrated_motion():
    """The adversary stops on its targets (a command of 0, every robot planning every tick), so its runs end formed:
    never before the formation bound on the integrated motion, mostly at it; on the euler motion its corner waits
    beat that bound as they beat the goal's."""
    ns, seeds = (4, 6), range(100, 106)
    recs = run_adversary("integrated", ns, seeds)
    assert all(r["formed_at_s"] is not None for r in recs) and not formed_beaten(recs)
    assert np.median([r["formed_at_s"] - r["formed_bound_s"] for r in recs]) <= 1e-9
    assert formed_beaten(run_adversary("euler", ns, seeds))
