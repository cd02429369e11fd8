"""Allocation policies, interchangeable behind one registry.

``allocators.make(name, **kwargs)`` builds a policy; ``allocators.available()`` lists the names.
Every policy implements :class:`warehouse_env.sim.allocation.Allocator`: ``policy.reset(warehouse,
num_robots)`` before an episode, then ``assignment = policy(view)`` once per decision step.
"""

from allocators.registry import available, make, register

__all__ = ["available", "make", "register"]
