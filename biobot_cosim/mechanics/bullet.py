"""PyBullet, imported and connected without the lines its C code prints to standard output.

PyBullet prints a build banner on import and 'argv[0]=' on connecting, straight to file descriptors
2 and 1, where they would land in every command's output and in the pipes of the study workers.
This module points both at /dev/null for those two moments; everything else imports pybullet from
here.
"""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def native_stdout_silenced():
    """Descriptors 1 and 2 at /dev/null inside the block (Python's own buffered output is flushed
    first; an exception still propagates and is shown after the block)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


with native_stdout_silenced():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def connect(gui: bool = False) -> BulletClient:
    """A new physics client of its own: DIRECT, or PyBullet's GUI window."""
    with native_stdout_silenced():
        return BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)


__all__ = ["pybullet", "BulletClient", "connect", "native_stdout_silenced"]
