"""demokit: demonstration datasets for robot learning (ManiSkill3 -> splits -> LeRobot / zarr)."""

__version__ = "0.1.0"
