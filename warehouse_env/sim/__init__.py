"""The simulation: robots serving a task flow in decision steps, and what an episode measures.

* :mod:`~warehouse_env.sim.simulator`: the simulator core (its dynamics), with its parts:
  :mod:`~warehouse_env.sim.state` (the state and its reads), :mod:`~warehouse_env.sim.config`
  (settings, an episode's outcome), :mod:`~warehouse_env.sim.motion` (the motion model),
  :mod:`~warehouse_env.sim.rules` (checks of inputs and assignments),
  :mod:`~warehouse_env.sim.segments` (the segment record, MTR bookkeeping) and
  :mod:`~warehouse_env.sim.task_queries` (what was and will be published).
* :mod:`~warehouse_env.sim.allocation`: the interface between the simulator and an allocator.
* :mod:`~warehouse_env.sim.matching`: the real-task matcher shared by allocators and envs.
* :mod:`~warehouse_env.sim.metrics`: the episode metrics (ERR, MPT, MTR, ...).
* :mod:`~warehouse_env.sim.scenario`, :mod:`~warehouse_env.sim.mapscenario`: scenarios (a
  warehouse, a task set and robot starts) for the presets and for any map file.
"""
