"""`Ahead`: run an iterator in a background thread, a few items ahead of its consumer.

Decoding, reading and detecting (OpenCV, onnxruntime: they release the GIL) then run beside
the fitting (torch) on a second core. An exception raised by the iterator is handed to the
consumer at the point it happened; :meth:`Ahead.close` stops the thread when the consumer stops.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Generic, TypeVar

__all__ = ["Ahead"]

T = TypeVar("T")
_END = object()


class Ahead(Generic[T]):
    """Iterate ``make()``'s items, produced ``depth`` ahead by a daemon thread.

    Args:
        make: called in the thread; returns the iterable to run (so its set-up, such as loading
            a detector, also runs beside the consumer).
        depth: how many items may wait in the queue.
        name: the thread's name.
    """

    def __init__(self, make: Callable[[], Iterable[T]], depth: int = 8, name: str = "smplify-ahead") -> None:
        self._make = make
        self._q: queue.Queue = queue.Queue(maxsize=max(1, int(depth)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def _put(self, item) -> bool:
        while not self._stop.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _work(self) -> None:
        try:
            for item in self._make():
                if self._stop.is_set() or not self._put(item):
                    return
        except BaseException as e:  # noqa: BLE001 - handed to the consumer
            self._put(e)
            return
        self._put(_END)

    def __iter__(self) -> Iterator[T]:
        while True:
            item = self._q.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item

    def take(self, limit: int, fits=None) -> list[T]:
        """The next ``limit`` items (fewer at the end, or once ``fits(items)`` says the batch is
        full). Returns ``[]`` at the end; raises the iterator's exception.

        The batches depend only on the items, never on timing, so a batch's results can be
        reproduced bit for bit."""
        out: list[T] = []
        while len(out) < limit and (fits is None or not out or fits(out)):
            item = self._q.get()
            if item is _END:
                self._q.put(_END)  # later takes see the end too
                break
            if isinstance(item, BaseException):
                raise item
            out.append(item)
        return out

    def close(self) -> None:
        """Stop the thread (items not yet consumed are dropped)."""
        self._stop.set()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> "Ahead[T]":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
