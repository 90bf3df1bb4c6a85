"""The dataset formats demokit reads and writes, one folder each (``maniskill/``, ``lerobot/``, ``zarr/``: its
detector, reader and writer), what they share (``base``: the ``Source`` protocol; ``export_frames``,
``export_read``), and the registry of formats (``registry``). Callers import from the modules: this package
hands on nothing, so a detector costs no reader's imports."""
