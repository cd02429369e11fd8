"""The simulation: robots serving a task flow in decision steps, and what an episode measures.

* :mod:`~warehouse_env.sim.simulator`: the simulator core.
* :mod:`~warehouse_env.sim.allocation`: the interface between the simulator and an allocator.
* :mod:`~warehouse_env.sim.matching`: the real-task matcher shared by allocators and envs.
* :mod:`~warehouse_env.sim.metrics`: the episode metrics (ERR, MPT, MTR, ...).
* :mod:`~warehouse_env.sim.scenario`, :mod:`~warehouse_env.sim.mapscenario`: scenarios (a
  warehouse, a task set and robot starts) for the presets and for any map file.
"""
