"""Figures (matplotlib, Agg canvases; no pyplot state): trajectories over the map, the paper's
Fig.-10 panels, run comparisons and animations. Array functions take plain arrays; the
``*_episode`` functions read a ``jaxwheel.sim.record.EpisodeRecord``."""

from jaxwheel.viz.animation import render_frames, video_format, write_video
from jaxwheel.viz.compare import compare_panels, compare_trajectories, run_from_record
from jaxwheel.viz.episode import animate_episode, plot_episode
from jaxwheel.viz.maps import draw_footprints, draw_map, footprint_polygons, grid_image, new_figure
from jaxwheel.viz.panels import draw_panels, panels_figure
from jaxwheel.viz.trajectory import draw_trajectory, trajectory_figure

__all__ = [
    "animate_episode", "compare_panels", "compare_trajectories", "draw_footprints", "draw_map",
    "draw_panels", "draw_trajectory", "footprint_polygons", "grid_image", "new_figure",
    "panels_figure", "plot_episode", "render_frames", "run_from_record", "trajectory_figure",
    "video_format", "write_video",
]
