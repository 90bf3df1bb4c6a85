"""The zarr format (a Diffusion Policy replay buffer): ``detect``, ``read``, ``write``."""
