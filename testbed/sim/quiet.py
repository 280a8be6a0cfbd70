"""Silence the C-level stdout chatter of PyBullet's URDF importer (b3Warning lines)."""
import contextlib
import ctypes
import os
import sys

_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_stdout():
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            _LIBC.fflush(None)  # C stdio buffers: flush into /dev/null before restoring
            os.dup2(saved, fd)
            os.close(saved)
