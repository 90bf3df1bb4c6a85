"""The dataset formats demokit reads and writes, one folder each (``maniskill/``, ``lerobot/``, ``zarr/``: its
detector, reader and writer) and what they share (``base``: ``Source`` and ``Format``; ``export_frames``,
``export_read``); ``demokit.registry`` lists them. Callers import from the modules: this package hands on
nothing, so a detector costs no reader's imports."""
