"""Reinforcement learning on the environments: agents, training scripts and the comparison.

* :mod:`~benchmarks.rl.ppo`: loading a saved PPO agent and playing it in its env.
* :mod:`~benchmarks.rl.agents`: the residual and maskable agents as ``simulate`` policies.
* :mod:`~benchmarks.rl.training`: what the training scripts share (budget, evaluation, log).
* :mod:`~benchmarks.rl.train_ppo`, :mod:`~benchmarks.rl.train_residual`,
  :mod:`~benchmarks.rl.train_maskable`: the training scripts (``python -m`` each).
* :mod:`~benchmarks.rl.comparison`: RL against the heuristics, paired, with learning curves.
"""
