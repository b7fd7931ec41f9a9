"""Point-cloud frames on the sensor link (issue 20 item 5): wire format, the chair simulator's
RS-Helios, the bridge's cloud -> scan step."""

import io

import numpy as np
import pytest

from jaxwheel.bridge.cloud_scans import CloudScans
from jaxwheel.bridge.config import BridgeCloudConfig, ChairSimConfig, SimLidarConfig
from jaxwheel.bridge.manifest import ChairGeometry
from jaxwheel.bridge.scan_link import (
    CloudMessage,
    ScanFormatError,
    ScanMessage,
    decode_message,
    encode_cloud,
    encode_scan,
)

CHAIR = ChairGeometry(0.1325, 0.496, 0.6, 0.2, 0.0)


def _cloud(points, seq=3):
    return CloudMessage(seq, 12.5, 32, (0.6, 0.2, 0.8, 0.0), np.asarray(points, np.float32))


def test_cloud_and_scan_frames_share_the_stream():
    pts = np.array([[1.0, 2.0, -0.5], [np.nan, np.nan, np.nan]], np.float32)
    scan = ScanMessage(1, 2.0, -np.pi, 0.5, 0.1, 10.0, np.ones(4, np.float32))
    buf = encode_cloud(_cloud(pts)) + encode_scan(scan)
    msg, used = decode_message(buf)
    assert isinstance(msg, CloudMessage) and used == 40 + 24
    assert msg.seq == 3 and msg.rings == 32 and msg.mount == pytest.approx((0.6, 0.2, 0.8, 0.0))
    assert np.array_equal(msg.points, pts, equal_nan=True)
    msg2, used2 = decode_message(buf[used:])
    assert isinstance(msg2, ScanMessage) and used2 == len(buf) - used
    assert decode_message(buf[: used - 1]) == (None, 0)  # incomplete: wait for more
    bad = bytearray(buf)
    bad[4] = 9  # version
    with pytest.raises(ScanFormatError, match="version"):
        decode_message(bytes(bad))
    assert np.allclose(msg.lidar_to_base()[:3, 3], [0.6, 0.2, 0.8])


def test_bad_clouds_give_no_scan():
    clouds = CloudScans(BridgeCloudConfig(), CHAIR)
    assert clouds.scan(_cloud(np.zeros((0, 3)))) is None  # empty
    assert clouds.scan(_cloud(np.full((10, 3), np.nan))) is None  # no return at all
    # Only the chair's own points (the seat below and behind the sensor) and the floor.
    own = np.array([[-0.3, -0.2, -0.1], [0.5, 0.0, -0.8]], np.float32)
    assert clouds.scan(_cloud(own)) is not None  # the floor point clears its bin
    assert clouds.scan(_cloud(own[:1])) is None
    assert clouds.dropped == 3
    wall = clouds.scan(_cloud([[2.0, 0.0, 0.0]]))
    assert wall.ranges[360] == pytest.approx(2.0) and np.isnan(wall.ranges[0])
    assert wall.angle_min == pytest.approx(-np.pi) and len(wall.ranges) == 720


def test_chair_sim_sends_helios_clouds_the_bridge_maps(tmp_path):
    from jaxwheel.bridge.chair_sim import ChairSimulator
    from jaxwheel.maps.grid import OccupancyGrid
    from jaxwheel.maps.io import save_map

    d = np.zeros((160, 160), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100  # an 8 m room, walls' faces 3.95 m away
    room = save_map(OccupancyGrid(d, 0.05, (-4.0, -4.0, 0.0)), tmp_path / "room.yaml")
    cfg = ChairSimConfig(map_yaml=str(room), lidar=SimLidarConfig(model="helios"))
    sim = ChairSimulator(cfg, out=io.StringIO())
    try:
        msg = sim.scan(1.0)
        assert isinstance(msg, CloudMessage) and msg.points.shape == (57600, 3)
        assert sim.publisher.max_backlog >= 4 * len(encode_cloud(msg))
        scan = CloudScans(BridgeCloudConfig(), CHAIR).scan(decode_message(encode_cloud(msg))[0])
        # Straight ahead the wall (the sensor is 0.6 m ahead of base_link); behind, the chair.
        assert scan.ranges[360] == pytest.approx(3.95 - 0.6, abs=0.05)
        assert np.isnan(scan.ranges[0])
    finally:
        sim.publisher.close()
