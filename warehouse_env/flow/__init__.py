"""The task flow: where and when tasks appear, and the sector-level data sets built from it.

* :mod:`~warehouse_env.flow.waves`: the default flow, merchants' orders released in waves; its
  parameters in :mod:`~warehouse_env.flow.wave_config`, its records (releases, released tasks)
  in :mod:`~warehouse_env.flow.wave_events`.
* :mod:`~warehouse_env.flow.poisson`: the legacy non-homogeneous Poisson flow.
* :mod:`~warehouse_env.flow.merchants`: the merchants' calendar both flows draw (its parameters
  in :mod:`~warehouse_env.flow.merchant_config`); :mod:`~warehouse_env.flow.common`: the flow
  names, frame and calendar constants and argument checks both flows share.
* :mod:`~warehouse_env.flow.profiles`: the synthetic data-set profiles (``synthetic-tg`` ...).
* :mod:`~warehouse_env.flow.dataset`: the data-set type, :class:`TaskFlowDataset`.
* :mod:`~warehouse_env.flow.formats`: its file formats and the loader of any source; the formats
  themselves in :mod:`~warehouse_env.flow.npz_format` (``.npz``) and
  :mod:`~warehouse_env.flow.csv_format` (long ``.csv``), their shared argument check in
  :mod:`~warehouse_env.flow.reader_args`.
"""
