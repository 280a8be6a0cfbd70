"""Silence the C-level stdout chatter of PyBullet's URDF importer (b3Warning lines)."""
import contextlib
import os
import sys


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
            os.dup2(saved, fd)
            os.close(saved)
