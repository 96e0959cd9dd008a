"""Logging for stages: a ``vpdr`` logger, and sending C++ libraries' output to the rule's log."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from pathlib import Path


def setup_logging(log_path=None, level: int = logging.INFO) -> None:
    """Log ``vpdr.*`` (and warnings) to ``log_path`` if given, else to stderr."""
    handler: logging.Handler
    if log_path is not None:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(log_path, mode="a")
    else:
        handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    logging.captureWarnings(True)


@contextlib.contextmanager
def redirect_fds(log_path):
    """Redirect the process's stdout and stderr file descriptors (1, 2) to ``log_path``.

    COLMAP (glog) and Open3D print from C++ straight to the file descriptors, bypassing
    Python's ``sys.stdout``; this makes their output land in the rule's log too.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(str(log_path), os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    saved = os.dup(1), os.dup(2)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (fd, *saved):
            os.close(f)


def progress(iterable, **kwargs):
    """tqdm progress bar, shown only when stderr is a terminal (quiet in rule logs)."""
    from tqdm.auto import tqdm

    kwargs.setdefault("disable", not sys.stderr.isatty())
    return tqdm(iterable, **kwargs)
