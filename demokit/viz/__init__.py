"""``demokit viz``: a Rerun recording (``.rrd``) of any dataset demokit reads, built with ``send_columns``."""

from demokit.viz.episode_spec import parse_episodes
from demokit.viz.rrd import VizResult, serve, write_recording

__all__ = ["VizResult", "parse_episodes", "serve", "write_recording"]
