"""The transport phase: form the structure, grip the body, carry it to a target point (pymunk backend).

``run_transport(config, policy, seed, target_m=(x, y), ...)`` runs one episode in three parts:

1. **Forming.** The policy (any ``swarm_env.Policy``, or a registered name such as ``"alg2"``) runs on a
   pymunk core until the structure reaches the goal state G(delta) (and, with ``hold_s``, stays there that long),
   or until ``form_s`` seconds have passed (then the episode fails: the body is never lifted).
2. **Gripping.** Every live robot grips the body with a pymunk ``PivotJoint``; the body becomes dynamic (mass
   ``body_mass_kg``); stuck robots are left on the floor (``PymunkBackend.start_transport``, on ``core.backend``).
3. **Carrying.** The robots drive the body toward ``target_m`` (their drive controller, not the policy: the grips
   fix the structure) until its centre of gravity is within ``tolerance_m`` of the target (success), the body tips
   over (``stop_on_tip``), or ``transport_s`` seconds have passed. Faults keep happening: the config's schedule and
   rates run on, and ``transport_events`` (``(seconds after gripping, kind, target)``) add events relative to the
   grip; a crash releases that robot's grip.

Every carrying tick records each gripping robot's vertical load (``swarm_env.physics.loads``: the least-norm
non-negative forces in static equilibrium with the weight; none when the body's gc is outside the grippers'
convex hull: tipped). The result is a plain dict (see ``run_transport``) that the evaluation suite's ``transport``
scenario reads.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from swarm_env import checks
from swarm_env.config import EnvConfig, as_config
from swarm_env.physics.params import PhysicsParams
from swarm_env.records import TransportFields
from swarm_env.rollout import EpisodePlan, Phase, rollout

__all__ = ["TransportPlan", "run_transport"]


def _policy(policy: Any, cfg: EnvConfig) -> Any:
    if isinstance(policy, str):
        from swarm_env.policies import make_policy

        return make_policy(policy, cfg)
    if not hasattr(policy, "predict"):
        raise ValueError(
            f"policy must be a registered policy name (e.g. 'alg2') or an object with predict(), got {policy!r}"
        )
    return policy


class TransportPlan(EpisodePlan):
    """The transport episode as two phases of ``swarm_env.rollout``: forming (the policy acts until the goal state
    has held ``hold_s``, at most ``form_s``), then carrying (grip, then the drive controller carries the body until it
    arrives, tips over or ``transport_s`` have passed). One environment per core (``single_env``), on the pymunk
    backend; ``run_transport`` runs one and takes the same keyword arguments.

    Parameters
    ----------
    target_m : (2,) float
        Where the body's centre of gravity should go, metres (world frame; the body starts with gc at
        ``config.body_geometry.gc``).
    form_s, hold_s, transport_s : float
        Time limit for forming, how long the goal state must hold before gripping, time limit for carrying, seconds.
    body_mass_kg, gravity_mps2 : float
        The body's mass (kg) and gravity (m/s^2): the weight the robots carry.
    speed_mps : float, optional
        Cruise speed of the body, m/s (default omega / 2); it slows down linearly within 2 * speed / 1 s of the
        target (``PymunkBackend.start_transport``, on ``core.backend``).
    tolerance_m : float
        Arrival: the body's gc within this distance of the target, metres.
    transport_events : sequence of (seconds after gripping, kind, target)
        Fault events timed from the grip (kinds as in ``swarm_env.faults``), e.g. ``[(2.0, "crash", 3)]``.
    stop_on_tip : bool
        End the episode (failed) on the first tick the body has no static equilibrium.
    """

    single_env = True

    def __init__(
        self,
        *,
        target_m: Sequence[float] = (1.0, 0.0),
        form_s: float = 60.0,
        hold_s: float = 0.0,
        transport_s: float = 120.0,
        body_mass_kg: float = 10.0,
        gravity_mps2: float = 9.81,
        speed_mps: float | None = None,
        tolerance_m: float = 0.05,
        transport_events: Sequence[Sequence[Any]] = (),
        stop_on_tip: bool = True,
    ) -> None:
        form_s = checks.positive(form_s, "form_s", unit="seconds")
        transport_s = checks.positive(transport_s, "transport_s", unit="seconds")
        tolerance_m = checks.positive(tolerance_m, "tolerance_m", unit="metres")
        hold_s = checks.finite(hold_s, "hold_s", lo=0.0, unit="seconds")
        body_mass_kg = checks.positive(body_mass_kg, "body_mass_kg", unit="kg")
        gravity_mps2 = checks.positive(gravity_mps2, "gravity_mps2", unit="m/s^2")
        if speed_mps is not None:
            speed_mps = checks.positive(speed_mps, "speed_mps", unit="m/s")
        target = np.asarray(target_m, dtype=np.float64).reshape(-1)
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target_m must be two finite numbers (x, y) in metres, got {target_m!r}")
        self.target = target
        self.form_s, self.hold_s, self.transport_s = form_s, hold_s, transport_s
        self.body_mass_kg, self.gravity_mps2, self.speed_mps = body_mass_kg, gravity_mps2, speed_mps
        self.tolerance_m, self.transport_events, self.stop_on_tip = tolerance_m, transport_events, stop_on_tip
        self.core: Any = None

    def phases(self) -> list[Phase]:
        self.forming = _Forming(self)
        self.carrying = _Carrying(self)
        return [self.forming, self.carrying]

    def result(self, core: Any, seed: int | None) -> dict[str, Any]:
        """What ``run_transport`` returns, after the rollout."""
        weight = float(self.body_mass_kg) * float(self.gravity_mps2)
        f, c = self.forming, self.carrying
        loads_arr = np.array(c.loads).reshape(-1, core.N)
        ok = ~np.array(c.tips, dtype=bool)
        shares = np.nanmax(loads_arr[ok], axis=1) / weight if ok.any() and weight > 0 else np.zeros(0)
        pose = core.backend.body_pose[0, :2] if f.formed else core.body.gc
        result: dict[str, Any] = {
            "formed": f.formed,
            "time_to_form_s": f.time_s,
            "transport_time_s": c.transport_time_s,
            "success": c.transport_time_s is not None and not c.tipped,
            "tipped": c.tipped,
            "tip_time_s": c.tip_time_s,
            "max_load_share": float(shares.max()) if shares.size else None,
            "final_distance_m": float(np.hypot(*(pose - self.target))),
            "weight_n": weight,
            "n_grippers_start": c.n_grippers_start,
            "time_s": np.array(c.times),
            "body_xy_m": np.array(c.xy).reshape(-1, 2),
            "body_angle_rad": np.array(c.ang),
            "tipped_per_tick": np.array(c.tips, dtype=bool),
            "n_grippers": np.array(c.grips, dtype=np.int64),
            "loads_n": loads_arr,
            "events": core.episode.event_records(core, 0),
        }
        result["record"] = core.records([0 if seed is None else seed], transport=[_fields(result)])[0]
        return result

    def record_fields(self) -> list[TransportFields]:
        return [_fields(self.result(self.core, None))]


def _fields(result: Mapping[str, Any]) -> TransportFields:
    """The record fields of a transport episode's result."""
    return TransportFields(
        transport_success=bool(result["success"]),
        transport_time_s=result["transport_time_s"],
        tipped=bool(result["tipped"]),
        max_load_share=result["max_load_share"],
    )


class _Forming(Phase):
    """The policy acts until the goal state has held ``hold_s`` (checked before every tick), at most ``form_s``."""

    def __init__(self, plan: TransportPlan) -> None:
        super().__init__()
        self.plan = plan
        self.formed = False
        self.time_s: float | None = None
        self.in_goal = 0
        self.hold_ticks = 0

    def max_ticks(self, core: Any) -> int:
        return round(self.plan.form_s / core.config.tick_s) + 1

    def begin(self, core: Any) -> None:
        if core.config.backend != "pymunk" or core.B != 1:
            raise ValueError("a transport episode runs on a pymunk core of one environment (backend='pymunk')")
        self.plan.core = core
        self.hold_ticks = round(self.plan.hold_s / core.config.tick_s)

    def done(self, core: Any) -> bool:
        self.in_goal = self.in_goal + 1 if core.metrics.goal[0] else 0
        if self.in_goal > self.hold_ticks:
            self.formed = True
            self.time_s = float(core.time_s[0])
        return self.formed


class _Carrying(Phase):
    """Grip, then drive the body to the target (zero commands: the drive controller moves the grippers), recording
    each tick's pose and loads, until it arrives, tips over (``stop_on_tip``) or ``transport_s`` have passed."""

    def __init__(self, plan: TransportPlan) -> None:
        super().__init__()
        self.plan = plan
        self.finished = False
        self.tipped = False
        self.tip_time_s: float | None = None
        self.transport_time_s: float | None = None
        self.n_grippers_start = 0
        self.t0 = 0.0
        self.times: list[float] = []
        self.xy: list[np.ndarray] = []
        self.ang: list[float] = []
        self.tips: list[bool] = []
        self.grips: list[int] = []
        self.loads: list[np.ndarray] = []

    def max_ticks(self, core: Any) -> int:
        return round(self.plan.transport_s / core.config.tick_s) if self.plan.forming.formed else 0

    def begin(self, core: Any) -> None:
        p = self.plan
        if not p.forming.formed:
            return
        core.backend.start_transport(
            [0], target_m=p.target, body_mass_kg=p.body_mass_kg, gravity_mps2=p.gravity_mps2, speed_mps=p.speed_mps
        )
        self.t0 = float(core.time_s[0])
        if p.transport_events:
            core.schedule_events(0, [(self.t0 + float(e[0]), *e[1:]) for e in p.transport_events])
        self.n_grippers_start = int(core.backend.gripping[0].sum())
        self.zero = np.zeros((1, core.N))

    def done(self, core: Any) -> bool:
        return self.finished

    def commands(self, core: Any) -> np.ndarray:
        return self.zero

    def after_tick(self, core: Any) -> None:
        t = float(core.time_s[0]) - self.t0
        self.times.append(t)
        self.xy.append(core.backend.body_pose[0, :2].copy())
        self.ang.append(float(core.backend.body_pose[0, 2]))
        self.tips.append(bool(core.backend.tipped[0]))
        self.grips.append(int(core.backend.gripping[0].sum()))
        self.loads.append(core.backend.load_n[0].copy())
        if core.backend.tipped[0] and not self.tipped:
            self.tipped = True
            self.tip_time_s = t
            if self.plan.stop_on_tip:
                self.finished = True
                return
        if float(np.hypot(*(core.backend.body_pose[0, :2] - self.plan.target))) <= self.plan.tolerance_m:
            self.transport_time_s = t
            self.finished = True


PLAN_KEYWORDS = frozenset(p for p in inspect.signature(TransportPlan.__init__).parameters if p != "self")
"""The keyword arguments of ``TransportPlan`` (``run_transport`` hands these to the plan, the rest to the config)."""


def run_transport(
    config: EnvConfig | Mapping[str, Any] | None = None,
    policy: Any = "alg2",
    seed: int | None = 0,
    *,
    options: Mapping[str, Any] | None = None,
    params: PhysicsParams | Mapping[str, Any] | None = None,
    on_tick: Callable[[Any], None] | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Form the structure with ``policy``, then grip the body and carry it to ``target_m``; one episode.

    Parameters
    ----------
    config : EnvConfig or mapping, optional
        The task (``backend`` is ignored: transport needs the pymunk backend); other keywords change its fields.
    policy : Policy or str
        Forms the structure: an object with SB3's ``predict`` over (M, obs_dim) observations, or a registered name.
    seed : int, optional
        Seed of the reset (initial angles, periods, phases, random faults).
    **kwargs
        The transport plan's keyword arguments (``TransportPlan``: ``target_m``, ``form_s``, ``hold_s``,
        ``transport_s``, ``body_mass_kg``, ``gravity_mps2``, ``speed_mps``, ``tolerance_m``, ``transport_events``,
        ``stop_on_tip``, documented there, with their defaults); every other keyword overrides a config field.
    options : mapping, optional
        Reset options (``angles``, ``phases``, ``periods``).
    params : PhysicsParams or mapping, optional
    on_tick : callable, optional
        Called with the core after every tick of both phases (the renderer uses it to collect frames).

    Returns
    -------
    dict with
        ``record`` (the episode's evaluation record, ``swarm_env.records``, transport fields filled),
        ``formed`` (bool), ``time_to_form_s`` (seconds from reset to gripping, None if never formed),
        ``transport_time_s`` (seconds from gripping to arrival, None if it did not arrive), ``success`` (arrived
        and never tipped), ``tipped`` (bool), ``tip_time_s`` (seconds after gripping, or None), ``max_load_share``
        (largest single load / weight over the carrying ticks that were not tipped; None if none),
        ``final_distance_m``, ``weight_n``, ``n_grippers_start``, ``events`` (every fault event, as
        ``EpisodeStats.event_records``), and per carrying tick: ``time_s`` (T,) seconds after gripping,
        ``body_xy_m`` (T, 2), ``body_angle_rad`` (T,), ``tipped_per_tick`` (T,) bool, ``n_grippers`` (T,) int,
        ``loads_n`` (T, N) newtons (NaN for robots not gripping, and on tipped ticks).
    """
    from swarm_env.core import make_core

    plan = TransportPlan(**{k: v for k, v in kwargs.items() if k in PLAN_KEYWORDS})
    cfg = as_config(config, **{k: v for k, v in kwargs.items() if k not in PLAN_KEYWORDS})
    pol = _policy(policy, cfg)
    core = make_core(cfg.replace(backend="pymunk"), batch_size=1, physics=params)
    core.reset(seed=seed, options=options)
    rollout(core, pol, plan.phases(), on_tick=on_tick)
    return plan.result(core, seed)
