"""Point-cloud frames of the sensor link to the mapper's scans (issue 20 item 5).

The bridge's planner maps from scans; a 3-D LiDAR's :class:`~jaxwheel.bridge.scan_link.
CloudMessage` goes through the simulator's pipeline first (:mod:`jaxwheel.maps.cloud`: NaN rows
dropped, ground removal, the height band, the self-filter, flattened to ``cloud.n_beams``
bins), on the scan subscriber's thread (numba, without the GIL). A frame with no usable point
(empty, all NaN, or only the chair's own) gives no scan: the scan watchdog's staleness stop
covers a sensor that sends only such frames.
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.bridge.config import BridgeCloudConfig
from jaxwheel.bridge.scan_link import CloudMessage, ScanMessage


class CloudScans:
    """``scan(msg) -> ScanMessage | None``; the pipeline is rebuilt when the mount changes."""

    def __init__(self, cfg: BridgeCloudConfig, chair) -> None:
        self.cfg = cfg
        self.chair = chair
        self._mount: tuple | None = None
        self._to_grid = None
        self.dropped = 0  # frames without a usable point

    def _pipeline(self, msg: CloudMessage):
        if self._to_grid is None or msg.mount != self._mount:
            from jaxwheel.maps.cloud import CloudToGrid
            from jaxwheel.sim.config import BodyConfig
            from jaxwheel.sim.objects3d import body_sections

            cfg = self.cfg
            sections = body_sections(BodyConfig().sections, self.chair)
            self._to_grid = CloudToGrid(
                msg.lidar_to_base(), sections, float(self.chair.footprint_half_width),
                floor_margin=cfg.floor_margin, max_height=cfg.max_obstacle_height,
                self_filter_margin=cfg.self_filter_margin, n_beams=cfg.n_beams,
                angle_min=-math.pi, range_min=cfg.range_min, range_max=cfg.range_max,
                cluster_m=cfg.cluster_m)
            self._mount = msg.mount
        return self._to_grid

    def scan(self, msg: CloudMessage) -> ScanMessage | None:
        points = np.asarray(msg.points, np.float32).reshape(-1, 3)
        ranges = self._pipeline(msg).scan(points) if len(points) else np.empty(0, np.float32)
        if not np.any(np.isfinite(ranges)):
            self.dropped += 1
            return None
        cfg = self.cfg
        return ScanMessage(seq=msg.seq, stamp=msg.stamp, angle_min=-math.pi,
                           angle_increment=2 * math.pi / cfg.n_beams, range_min=cfg.range_min,
                           range_max=cfg.range_max, ranges=ranges)
