"""The task flow: where and when tasks appear, and the sector-level data sets built from it.

* :mod:`~warehouse_env.flow.waves`: the default flow, merchants' orders released in waves.
* :mod:`~warehouse_env.flow.poisson`: the legacy non-homogeneous Poisson flow.
* :mod:`~warehouse_env.flow.profiles`: the synthetic data-set profiles (``synthetic-tg`` ...).
* :mod:`~warehouse_env.flow.dataset`: the data-set type, :class:`TaskFlowDataset`.
* :mod:`~warehouse_env.flow.formats`: its file formats (``.npz``, long ``.csv``) and the loader.
"""
