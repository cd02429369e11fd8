"""Episode recordings: what ``simulate --record`` writes and ``replay`` plays.

* :mod:`~warehouse_env.recording.episode`: the recording, its recorder and its file format.
* :mod:`~warehouse_env.recording.legs`: robot legs rebuilt node by node after the run.
* :mod:`~warehouse_env.recording.over_time`: the metrics over time of a recording.
"""

from warehouse_env.recording.episode import (
    EpisodeRecorder,
    Recording,
    RecordingConfig,
    load_recording,
    run_recorded,
    save_recording,
)

__all__ = [
    "EpisodeRecorder",
    "Recording",
    "RecordingConfig",
    "load_recording",
    "run_recorded",
    "save_recording",
]
