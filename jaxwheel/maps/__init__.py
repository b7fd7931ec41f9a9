"""Occupancy grids, map files, Nav2 costmaps, signed distance fields, simulated LiDAR, mapping."""

from jaxwheel.maps.config import CostmapConfig, LidarConfig, MapConfig, MapperConfig
from jaxwheel.maps.costmap import distance_transform, inflate_costmap
from jaxwheel.maps.grid import Costmap, GridGeometry, OccupancyGrid
from jaxwheel.maps.io import MapError, load_map, save_map
from jaxwheel.maps.lidar import (
    beam_angles,
    lidar_pose,
    pointcloud_to_grid_hits,
    pointcloud_to_scan,
    raycast,
    simulate_scan,
)
from jaxwheel.maps.mapper import (
    MapperState,
    OccupancyMapper,
    mapper_init,
    mapper_to_grid,
    mapper_update,
)
from jaxwheel.maps.sdf import SignedDistanceField, sdf_query, signed_distance_field

__all__ = [
    "Costmap",
    "CostmapConfig",
    "GridGeometry",
    "LidarConfig",
    "MapConfig",
    "MapError",
    "MapperConfig",
    "MapperState",
    "OccupancyGrid",
    "OccupancyMapper",
    "SignedDistanceField",
    "beam_angles",
    "distance_transform",
    "inflate_costmap",
    "lidar_pose",
    "load_map",
    "mapper_init",
    "mapper_to_grid",
    "mapper_update",
    "pointcloud_to_grid_hits",
    "pointcloud_to_scan",
    "raycast",
    "save_map",
    "sdf_query",
    "signed_distance_field",
    "simulate_scan",
]
