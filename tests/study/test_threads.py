"""What a study's threads share is made before they start (jobs = 2 trains and evaluates in two threads)."""

from __future__ import annotations

from tqdm.contrib.concurrent import ensure_lock
from tqdm.std import tqdm

from demokit.study.work import import_before_threads


def test_tqdm_lock_outlives_datasets_thread_map():
    """`datasets` loads through tqdm's thread_map, whose lock guard deletes a class lock it made itself: a
    second thread's bar then fails with "type object 'tqdm' has no attribute '_lock'". After
    import_before_threads the lock exists first, so no guard deletes it."""
    saved = tqdm.__dict__.get("_lock")
    try:
        if saved is not None:
            del tqdm._lock  # as in a fresh process, before any bar
        with ensure_lock(tqdm):
            pass
        assert "_lock" not in tqdm.__dict__  # the race: the guard took its own lock away again
        import_before_threads()
        with ensure_lock(tqdm):
            pass
        assert "_lock" in tqdm.__dict__
    finally:
        if saved is not None:
            tqdm.set_lock(saved)
