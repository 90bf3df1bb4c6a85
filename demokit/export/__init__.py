"""Export ManiSkill trajectories to LeRobot v3.0 or Diffusion Policy zarr, padded to a shared Layout.

``export_dataset(paths, fmt, out, **options)`` is the one library call: an ``ExportRequest`` is resolved
(``plan.resolve``) into an ``ExportPlan`` (layout, fps, tasks, statistics, episodes with mixture repeats),
which ``writers.WRITERS[fmt](plan, tmp)`` writes into an atomic temporary sibling of ``out``; the plan and
the writer's result make the ``ExportManifest`` (``record``), and the folder is renamed into place.
``export_workspace`` does the same per split of a workspace, with one layout and union statistics.

Modules: ``inputs`` (sources, env facts, layout, cameras, union stats), ``norm_stats`` (the statistics),
``plan``, ``writers`` (the registry of writers), ``lerobot_format``, ``zarr_format``, ``maniskill_format`` (each
through its format's ``formats/<name>/write.py``), ``record`` (the manifest), ``run`` (``export_dataset``,
``export_workspace``). Callers import from the module (this package hands on nothing,
so ``demokit export --help`` and the registry stay cheap).
"""
