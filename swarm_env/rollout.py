"""The one episode loop: a policy drives an already reset core, phase after phase, with hooks.

Every caller that runs episodes goes through ``rollout``: the evaluation harness, ``swarm-env render`` and
``swarm-env demo``, the reproduction of the paper's experiment and the transport phase. A tick of the loop is::

    obs = core.observe()                       # (B, N, obs_dim)
    policy.observe_state(snapshot)             # privileged policies only: a read-only copy of the state
    actions, _ = policy.predict(obs (B*N, obs_dim), episode_start=..., deterministic=...)
    core.step(actions (B, N))                  # or core.step_commands(phase.commands(core))
    phase.after_tick(core); on_tick(core)

An episode is a sequence of ``Phase`` objects. The default is one phase in which the policy acts until the
config's time limit. A phase can end early (``done``), replace the policy by its own angular speed commands
(``commands``: the robots of a lifted body are driven by their controller, not by the policy), set the core up when
it begins (``begin``: grip the body) and watch every tick (``after_tick``: record loads). An ``EpisodePlan`` is
the phases of one episode and the record fields they produce; a scenario's plan comes from
``swarm_env.evaluation.harness.episode_plan``, so the harness and the renderer run every scenario the same way.

``episode_start`` is True for every row on the first policy call of a rollout and False afterwards (SB3's
convention); ``deterministic`` is passed through (True by default: evaluation).

A policy never gets the core: a local policy sees its observation and nothing else. A privileged policy (one that
declares ``privileged = True`` and has ``observe_state``: the oracle) also gets a read-only ``StateSnapshot`` of
the state before every ``predict`` (``swarm_env.snapshot``: copies, not views of the core's arrays). A policy with
a ``bind`` method is refused: policies used to get the live core through it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from swarm_env.snapshot import StateSource, wants_state

if TYPE_CHECKING:
    from swarm_env.core import Core
    from swarm_env.policies import Policy
    from swarm_env.records import TransportFields

__all__ = ["EpisodePlan", "Phase", "rollout"]


class Phase:
    """One stretch of an episode (the base class: the policy acts, every hook does nothing).

    Parameters
    ----------
    ticks : int, optional
        The most ticks this phase runs; None: until the config's time limit (``core.truncated``).
    """

    def __init__(self, ticks: int | None = None) -> None:
        if ticks is not None and not (isinstance(ticks, (int, np.integer)) and ticks >= 0):
            raise ValueError(f"ticks must be a whole number >= 0 or None, got {ticks!r}")
        self.ticks = ticks

    def max_ticks(self, core: Core) -> int:
        """How many ticks the phase may run from now."""
        if self.ticks is not None:
            return int(self.ticks)
        return max(0, core.config.max_ticks - int(core.tick.min()))

    def begin(self, core: Core) -> None:
        """Called once, before the phase's first tick."""

    def done(self, core: Core) -> bool:
        """Checked before every tick: True ends the phase."""
        return False

    def commands(self, core: Core) -> NDArray[np.float64] | None:
        """This tick's angular speed commands (B, N) rad/s, or None: the policy acts."""
        return None

    def after_tick(self, core: Core) -> None:
        """Called after every tick of the phase."""


class EpisodePlan:
    """The phases of one episode and what they add to its records (the base class: one policy phase).

    ``single_env``: the plan runs on cores of one environment (the harness batches such episodes one by one).
    """

    single_env = False

    def phases(self) -> list[Phase]:
        """Fresh phases for one rollout."""
        return [Phase()]

    def record_fields(self) -> list[TransportFields] | None:
        """Per environment, the transport fields of the records of the last rollout; None: no transport phase."""
        return None


def rollout(
    core: Core,
    policy: Policy,
    phases: Sequence[Phase] | None = None,
    *,
    deterministic: bool = True,
    on_tick: Callable[[Core], None] | None = None,
    stop: Callable[[Core], bool] | None = None,
) -> int:
    """Run ``policy`` on an already reset ``core`` through ``phases`` (default: one policy phase to the time limit).

    ``on_tick(core)`` is called after every tick; ``stop(core)``, checked before every tick, ends the whole rollout.
    Returns the number of ticks run.
    """
    if not hasattr(policy, "predict"):
        raise ValueError(f"policy must have SB3's predict(observation, ...), got {policy!r}")
    source = StateSource(core) if wants_state(policy) else None
    B, N = core.B, core.N
    start = np.ones(B * N, dtype=bool)
    ticks = 0
    for phase in [Phase()] if phases is None else phases:
        phase.begin(core)
        for _ in range(phase.max_ticks(core)):
            if phase.done(core) or (stop is not None and stop(core)):
                break
            cmd = phase.commands(core)
            if cmd is None:
                obs = core.observe().reshape(B * N, -1)
                if source is not None:
                    policy.observe_state(source.snapshot(core))  # type: ignore[attr-defined]
                actions, _ = policy.predict(obs, episode_start=start, deterministic=deterministic)
                start[:] = False
                core.step(np.asarray(actions).reshape(B, N))
            else:
                core.step_commands(cmd)
            ticks += 1
            phase.after_tick(core)
            if on_tick is not None:
                on_tick(core)
        else:
            continue
        if stop is not None and stop(core):
            break
    return ticks
