"""Episode-level writers (ManiSkill ``.h5``/``.json``, LeRobot, zarr) and the frames and statistics they
share. The registry keyed by ``demokit export --format`` is ``demokit.export.writers.WRITERS``."""
