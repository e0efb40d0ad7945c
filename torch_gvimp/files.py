"""Files written atomically, plain-data conversion and the package version: one copy of each.

Used by every layer that writes (``sdf.SDFGrid.save``, ``io``, ``distributed``, the CLI); this
module imports nothing from the package.
"""
from __future__ import annotations

import contextlib
import math
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "atomic_write", "plain", "package_version", "VERSION"]

#: the source tree's version (``torch_gvimp.__version__``)
VERSION = "0.1.0"


def package_version() -> str:
    """The installed torch_gvimp version (the source tree's ``__version__`` when not installed)."""
    try:
        from importlib.metadata import version
        return version("torch_gvimp")
    except Exception:  # not installed (source checkout on sys.path)
        return VERSION


def _default_mode(tmp):
    """mkstemp files are 0600; give the result the mode a plain open() would (0666 & ~umask)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)


@contextlib.contextmanager
def atomic_path(path):
    """Context manager yielding a temporary path next to ``path``; on a clean exit the file written
    there is renamed to ``path`` (with the mode a plain ``open`` would give it), on an exception
    (KeyboardInterrupt included) it is removed, so ``path`` is either the complete new file or
    untouched."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path}: the folder {folder} does not exist; create it or pick another path")
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".part", dir=folder)
    os.close(fd)
    try:
        yield tmp
        _default_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def atomic_write(path, write):
    """Call ``write(file_object)`` on a temporary binary file next to ``path`` (flushed and
    fsynced), then rename it to ``path`` (see :func:`atomic_path`). Returns ``path``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    return os.fspath(path)


def plain(obj, nonfinite=lambda x: x, unknown=repr):
    """A copy of ``obj`` made of dicts (string keys), lists, str, int, float, bool and None:
    tensors and arrays become lists, NumPy scalars Python numbers, paths strings; non-finite
    floats go through ``nonfinite`` (JSON has none: pass e.g. ``lambda x: None``), anything else
    through ``unknown`` (default its repr)."""
    import numpy as np
    import torch

    def conv(o):
        if isinstance(o, dict):
            return {str(k): conv(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [conv(v) for v in o]
        if isinstance(o, (torch.Tensor, np.ndarray)):
            return conv(o.tolist())
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return conv(o.item())
        if isinstance(o, float) and not math.isfinite(o):
            return nonfinite(o)
        if isinstance(o, (str, int, float, bool)) or o is None:
            return o
        if isinstance(o, Path):
            return str(o)
        return unknown(o)
    return conv(obj)
