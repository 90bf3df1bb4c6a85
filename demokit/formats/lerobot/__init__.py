"""The LeRobot v3.0 dataset format: ``detect``, ``read``, ``write``."""
