"""The pymunk backend: two-wheeled robots with real contacts, and the transport phase (``docs/physics.md``).

``swarm_env.core.make_core(config)`` with ``backend="pymunk"`` (or ``swarm_env.parallel_env(backend="pymunk")``)
builds a ``swarm_env.core.Core`` whose backend (``PymunkBackend``, the motion, sync and pose hooks the core calls)
simulates the motion of each tick with pymunk; the same state arrays and step contract as the kinematic backend.
What only this backend has (real positions, headings, the body's pose, loads, ``start_transport``) is on
``core.backend``. ``swarm_env.physics.transport.run_transport`` (import it from that module) forms the
structure, lifts the body and carries it to a target, reporting each robot's vertical load.

Nothing heavy is imported with this package: pymunk loads when the first pymunk core is built.
"""

from __future__ import annotations

from typing import Any

from swarm_env.physics.params import PhysicsError, PhysicsParams

__all__ = ["PhysicsError", "PhysicsParams", "PymunkBackend"]


def __getattr__(name: str) -> Any:
    if name == "PymunkBackend":  # pymunk itself loads with it
        from swarm_env.physics.core import PymunkBackend

        return PymunkBackend
    raise AttributeError(f"module 'swarm_env.physics' has no attribute {name!r}")
