"""Silence PyBullet's C-level chatter: the build banner its import prints to stderr, and the
b3Warning lines of its URDF importer on stdout."""
import contextlib
import ctypes
import importlib.abc
import importlib.machinery
import os
import sys

_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def _quiet_fd(stream):
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):   # no real descriptor (captured, closed)
        yield
        return
    stream.flush()
    saved = os.dup(fd)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            _LIBC.fflush(None)  # C stdio buffers: flush into /dev/null before restoring
            os.dup2(saved, fd)
            os.close(saved)


def quiet_stdout():
    return _quiet_fd(sys.stdout)


def quiet_stderr():
    return _quiet_fd(sys.stderr)


class _QuietLoader(importlib.abc.Loader):
    """Runs the wrapped extension loader with stdout and stderr sent to /dev/null."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        with _quiet_fd(sys.stdout), _quiet_fd(sys.stderr):
            return self.loader.create_module(spec)

    def exec_module(self, module):
        with _quiet_fd(sys.stdout), _quiet_fd(sys.stderr):
            self.loader.exec_module(module)


class _QuietPybullet(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != "pybullet":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


def install() -> None:
    """Make every later `import pybullet` in this process quiet (the banner is printed once,
    at the import, wherever in the package or its tests that first happens)."""
    if "pybullet" not in sys.modules and not any(isinstance(f, _QuietPybullet) for f in sys.meta_path):
        sys.meta_path.insert(0, _QuietPybullet())
