"""Refusing a second thread inside an object that holds per-call buffers.

The real-time objects (`RealtimeFRS`, `RealtimeMarkov`) stage each call's inputs in buffers they
own and replay one launch sequence over them: two threads in one object at once would mix their
calls and return wrong numbers. What may be shared between threads: nothing mutable; give each
thread its own `Engine` and real-time objects (they are cheap next to a call's work), and these
objects refuse, with an `InputError`, a call that arrives while another thread is inside.
"""
import threading

from warpfrs.errors import InputError


class OneCaller:
    """A context manager that lets one thread in at a time and refuses the others at once."""

    def __init__(self, owner: str):
        self.owner, self._lock = owner, threading.Lock()

    def __enter__(self):
        if not self._lock.acquire(blocking=False):
            raise InputError(f"{self.owner}: already in use by another thread; give each thread its own "
                             f"{self.owner} (and Engine)")
        return self

    def __exit__(self, *exc):
        self._lock.release()
        return False
