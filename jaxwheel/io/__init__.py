"""Logs of runs: rosbag2/MCAP (``rosbag``), trajectory CSV and numpy-safe JSON (``records``).

Every writer takes plain arrays; the ``*_record_*`` adapters (and the array writers given an
``EpisodeRecord`` in place of ``t``) read a ``jaxwheel.sim.record.EpisodeRecord``.
"""

from jaxwheel.io.records import (
    RecordError,
    read_json,
    read_trajectory_csv,
    to_jsonable,
    write_json,
    write_record_csv,
    write_trajectory_csv,
)
from jaxwheel.io.rosbag import BagError, BagWriter, write_episode_bag, write_record_bag

__all__ = [
    "BagError", "BagWriter", "RecordError", "read_json", "read_trajectory_csv", "to_jsonable",
    "write_episode_bag", "write_json", "write_record_bag", "write_record_csv",
    "write_trajectory_csv",
]
