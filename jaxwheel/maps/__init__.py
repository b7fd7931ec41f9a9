"""Occupancy grids, map files, Nav2 costmaps, signed distance fields, simulated LiDAR, mapping.

The names below are imported lazily (PEP 562): ``import jaxwheel.maps`` (and the controller,
which only needs the signed distance field type) does not pay for numba, scipy.ndimage or the
mapper until they are used; this keeps the deployed bridge's start-up short.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

_MODULE_OF = {
    "CostmapConfig": "config",
    "LidarConfig": "config",
    "MapConfig": "config",
    "MapperConfig": "config",
    "distance_transform": "costmap",
    "inflate_costmap": "costmap",
    "Costmap": "grid",
    "GridGeometry": "grid",
    "OccupancyGrid": "grid",
    "MapError": "io",
    "load_map": "io",
    "save_map": "io",
    "beam_angles": "lidar",
    "lidar_pose": "lidar",
    "raycast": "lidar",
    "simulate_scan": "lidar",
    "MapperState": "mapper",
    "OccupancyMapper": "mapper",
    "mapper_init": "mapper",
    "mapper_to_grid": "mapper",
    "mapper_update": "mapper",
    "SignedDistanceField": "sdf",
    "sdf_query": "sdf",
    "signed_distance_field": "sdf",
}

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
    "raycast",
    "save_map",
    "sdf_query",
    "signed_distance_field",
    "simulate_scan",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # static analysers and IDEs see the eager imports
    from jaxwheel.maps.config import CostmapConfig, LidarConfig, MapConfig, MapperConfig
    from jaxwheel.maps.costmap import distance_transform, inflate_costmap
    from jaxwheel.maps.grid import Costmap, GridGeometry, OccupancyGrid
    from jaxwheel.maps.io import MapError, load_map, save_map
    from jaxwheel.maps.lidar import (
        beam_angles,
        lidar_pose,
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
