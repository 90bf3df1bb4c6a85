"""Convert demos to another control / observation mode with ManiSkill's own replay tool."""

from demokit.replay.core import ReplayResult, replay_file, shard_plan, shard_size_for

__all__ = ["ReplayResult", "replay_file", "shard_plan", "shard_size_for"]
