"""PyBullet, imported and connected without the lines its C code prints to standard output.

PyBullet prints a build banner on import and 'argv[0]=' on connecting, straight to file descriptors
2 and 1, where they would land in every command's output and in the pipes of the study workers.
This module points both at /dev/null for those two moments; everything else imports pybullet from
here.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading

# one silenced moment at a time: two threads saving and restoring descriptors 1 and 2 in turn would
# leave them at /dev/null for the rest of the process
_SILENCE_LOCK = threading.RLock()


@contextlib.contextmanager
def native_stdout_silenced():
    """Descriptors 1 and 2 at /dev/null inside the block (Python's own buffered output is flushed
    first; an exception still propagates and is shown after the block). One thread at a time: the
    process's descriptors are restored whatever other threads do (what they print natively inside the
    block, a few milliseconds, is lost)."""
    with _SILENCE_LOCK:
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


def gui_problem(timeout_s: float = 30.0) -> str | None:
    """Why PyBullet's GUI cannot open here (None: it can). Tried in a child process, because
    PyBullet ends the whole process when it cannot reach the display."""
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if not display:
        return "no display here (DISPLAY is not set)"
    probe = "import pybullet as p\nc = p.connect(p.GUI)\nif c < 0: raise SystemExit(3)\np.disconnect(c)\n"
    try:
        done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return f"PyBullet's window did not open on DISPLAY={display} within {timeout_s:g} s"
    if done.returncode != 0:
        words = ("cannot", "error", "fail", "unable")
        said = [ln for ln in (done.stderr + done.stdout).splitlines() if any(w in ln.lower() for w in words)]
        return f"PyBullet cannot open its window on DISPLAY={display}" + (f" ({said[-1].strip()})" if said else "")
    return None


def connect(gui: bool = False) -> BulletClient:
    """A new physics client of its own: DIRECT, or PyBullet's GUI window."""
    with native_stdout_silenced():
        return BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)


__all__ = ["pybullet", "BulletClient", "connect", "gui_problem", "native_stdout_silenced"]
