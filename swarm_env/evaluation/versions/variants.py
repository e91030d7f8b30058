"""The variant builders that versions share: (label, config overrides) of one track variant from its numbers.

Each builder takes the variant's own numbers (robots, rates, bodies) and its track's knobs as keywords, so that a
version states its knobs once (``BenchmarkVersion.knobs``) and its variants as calls.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

from swarm_env.ring import TWO_PI

Variant = tuple[str, dict[str, Any]]


def ideal_gap(n: int) -> float:
    """The even gap 2*pi/n of n robots, radians."""
    return TWO_PI / n


def on_ring(n: int, *, delta_x_ideal: float, episode_s: float, **fields: Any) -> dict[str, Any]:
    """The config overrides of ``n`` robots with ``fields``, delta a multiple of the ideal gap."""
    return {"n_robots": n, **fields, "delta_rad": delta_x_ideal * ideal_gap(n), "episode_s": episode_s}


def precision(n: int, *, delta_x_ideal: float, episode_s: float) -> Variant:
    """``n`` robots on the circle, delta a multiple of the ideal gap."""
    return f"n{n}", on_ring(n, delta_x_ideal=delta_x_ideal, episode_s=episode_s)


def scale(n: int, *, delta_x_ideal: float, episode_s: float) -> Variant:
    """A large ring: speed and robot size scaled with the gap.

    A tick's travel at full speed is a tenth of the ideal gap and the least separation about a tenth too: with
    Table 1's speed a dense ring's order rule would hold back every robot (it lets a robot close at most half the
    free space to a neighbour per tick), and no controller could come near the bound."""
    g = ideal_gap(n)
    return f"n{n}", {"n_robots": n, "delta_rad": delta_x_ideal * g, "robot_radius_m": 0.1 * g,
                     "max_speed_mps": 2.0 * g, "episode_s": episode_s}


def resilience(n: int, crash: float, stuck: float, join: float, burst_s: float, burst: int, *, theta_x_ideal: float,
               delta_x_ideal: float, min_live_fraction: float, episode_s: float, label: str | None = None) -> Variant:
    """Poisson crashes, stuck robots and joins (rates in 1/s), and a burst of ``burst`` failures (crash, stuck,
    crash, ...) at ``burst_s``; ``n // 2`` spare slots; theta and delta multiples of the ideal gap. ``label``
    defaults to one that names every rate."""
    g = ideal_gap(n)
    events = tuple((burst_s, "crash" if j % 2 == 0 else "stuck", -1) for j in range(burst))
    label = label or f"n{n}-crash{crash:g}-stuck{stuck:g}-join{join:g}-burst{burst}"
    return label, {
        "n_robots": n, "n_spare": n // 2, "theta_rad": theta_x_ideal * g, "delta_rad": delta_x_ideal * g,
        "crash_rate_hz": crash, "stuck_rate_hz": stuck, "join_rate_hz": join,
        "min_live_robots": math.ceil(min_live_fraction * n), "fault_events": events, "episode_s": episode_s,
    }


def realism(n: int, noise: float, loss: float, accel: float, kmin: int, kmax: int, *, delta_x_ideal: float,
            episode_s: float) -> Variant:
    """Sensor noise (rad), lost messages (probability), actuator lag (rad/s^2), planning periods jittered in
    ``kmin..kmax`` ticks."""
    return f"n{n}-noise{noise:g}-loss{loss:g}-accel{accel:g}-k{kmin}to{kmax}", on_ring(
        n, sensor_noise_rad=noise, message_loss_prob=loss, max_accel_radps2=accel, period_ticks=kmin,
        period_max_ticks=kmax, delta_x_ideal=delta_x_ideal, episode_s=episode_s)


def bodies(label: str, n: int, *, delta_x_ideal: float, episode_s: float, **body: Any) -> Variant:
    """``n`` robots around the body given by the ``body*`` config fields."""
    return label, {"n_robots": n, "delta_rad": delta_x_ideal * ideal_gap(n), "episode_s": episode_s, **body}


def carry(label: str, n: int, body: dict[str, Any], crash_s: tuple[float, ...], *,
          delta_rad: float) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """A transport variant on the pymunk backend: form around ``body``, grip it and carry it 1.1 m, robot k
    crashing at ``crash_s[k]`` seconds into the carry. Returns (label, config overrides, transport plan)."""
    cfg = {"n_robots": n, "delta_rad": delta_rad, "backend": "pymunk", **body}
    run = {"target_m": [1.0, 0.5], "form_s": 60.0, "transport_s": 60.0,
           "transport_events": [[t, "crash", k] for k, t in enumerate(crash_s)]}
    return label, cfg, run


BUILDERS = {"precision": precision, "scale": scale, "resilience": resilience, "realism": realism, "bodies": bodies,
            "transport": carry}
"""The builder of each track these versions share, by track name."""


def with_knobs(knobs: Mapping[str, Mapping[str, Any]]) -> SimpleNamespace:
    """The builders of the shared tracks that ``knobs`` names, each with its track's knobs bound:
    ``with_knobs(KNOBS).realism(12, ...)`` is ``realism(12, ..., **KNOBS["realism"])``."""
    return SimpleNamespace(**{track: functools.partial(BUILDERS[track], **k) for track, k in knobs.items()
                              if track in BUILDERS})
