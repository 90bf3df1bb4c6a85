"""The resolve layer: a command's flags plus the workspace (the one holding its paths, or the working
folder's) turned into explicit paths and typed requests, by command (``audit``, ``generate``, ``replay``,
``splits``, ``study``, ``viz``).

Only ``demokit/commands/`` and ``demokit/pipeline/`` call it; below it, jobs take explicit paths and values and
never call ``find_workspace`` or read the working folder (``tests/integration/test_layers.py``). Callers import its
modules (``from demokit.resolve.replay import replay_jobs``): this face hands on nothing.
"""
