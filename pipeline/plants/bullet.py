"""A quiet PyBullet DIRECT client.

The C library prints its build banner on import (to descriptor 2) and ``argv[0]=`` on every
connect (to descriptor 1), interleaving with the stages' own output. Both calls run here with
descriptors 1 and 2 pointed at /dev/null; nothing else is silenced, and an error in either still
raises as usual.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

_LIBC = ctypes.CDLL(None)  # this process's C library: its stdio buffers may hold what was printed


@contextlib.contextmanager
def c_output_silenced():
    """Descriptors 1 and 2 to /dev/null for the block (Python's and C's buffers flushed around it)."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no such descriptors: nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _LIBC.fflush(None)  # C's buffered output goes to /dev/null, not to the restored descriptors
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with c_output_silenced():
    import pybullet  # re-exported: the plants' one import of it
    from pybullet_utils.bullet_client import BulletClient


class _BoundClient(BulletClient):
    """A :class:`BulletClient` that binds each pybullet function to its client id once.

    ``BulletClient.__getattr__`` builds a new ``functools.partial`` on every lookup (through
    ``inspect.isbuiltin``): about 1.5 µs, paid twice per physics step, which was a third of a
    1 kHz plant step's cost. The first lookup of a name is kept on the instance (the same partial,
    so the same calls), except ``disconnect``, which resets the client id and drops the kept ones.
    """

    _OWN = ("_client", "_shapes", "_pid")

    def __getattr__(self, name):
        attribute = super().__getattr__(name)
        if name == "disconnect":  # the kept functions carry the old client id, which PyBullet reuses
            for kept in [k for k in self.__dict__ if k not in self._OWN]:
                del self.__dict__[kept]
        else:
            self.__dict__[name] = attribute
        return attribute


def direct_client() -> BulletClient:
    """A new physics server in this process (``pybullet.DIRECT``), without the connect message."""
    with c_output_silenced():
        return _BoundClient(connection_mode=pybullet.DIRECT)
