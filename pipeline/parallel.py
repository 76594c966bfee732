"""Dask over chunks: local threads by default, a ``distributed`` scheduler when given.

Chunk functions take plain arguments (paths, index ranges) and write their own output region,
so nothing heavy travels to the workers; each worker loads what it needs once
(:func:`worker_cached`). A tqdm bar follows the completed chunks.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import dask
from dask.callbacks import Callback
from tqdm import tqdm

_CACHE: dict = {}
_LOCK = threading.Lock()


def worker_cached(key, build: Callable[[], object]):
    """``build()`` once per worker process for ``key`` (e.g. a ray-casting scene from its file)."""
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = build()
        return _CACHE[key]


class _Bar(Callback):
    def __init__(self, bar: tqdm, keys: set):
        super().__init__()
        self.bar, self.keys = bar, keys

    def _posttask(self, key, result, dsk, state, id):  # noqa: A002 (dask's signature)
        if key in self.keys:
            self.bar.update(1)


def map_chunks(fn: Callable, args: Sequence[tuple], scheduler: str | None = None,
               desc: str = "", num_workers: int | None = None) -> list:
    """``[fn(*a) for a in args]`` as Dask tasks, results in input order.

    Parameters
    ----------
    scheduler : None for the local threaded scheduler, or the address of a
        ``dask.distributed`` scheduler ("tcp://host:8786").
    """
    tasks = [dask.delayed(fn, pure=False)(*a) for a in args]
    bar = tqdm(total=len(tasks), desc=desc, unit="chunk", leave=False, disable=not tasks)
    try:
        if scheduler:
            from distributed import Client, wait

            with Client(scheduler) as client:
                futures = client.compute(tasks)
                for f in futures:
                    f.add_done_callback(lambda _f: bar.update(1))
                wait(futures)
                return client.gather(futures)
        keys = {t.key for t in tasks}
        with _Bar(bar, keys):
            return list(dask.compute(*tasks, scheduler="threads", num_workers=num_workers))
    finally:
        bar.close()
