"""Convert demos to another control / observation mode with ManiSkill's own replay tool."""

from demokit.replay.core import ReplayOptions, ReplayResult, replay_file, shard_plan, shard_size_for

__all__ = ["ReplayOptions", "ReplayResult", "replay_file", "shard_plan", "shard_size_for"]
