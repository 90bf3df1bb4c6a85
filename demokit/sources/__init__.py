"""Episode sources: one reader per format, each yielding the same Episodes (``demokit.registry`` opens
any path with the reader its format needs)."""
