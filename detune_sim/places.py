"""Whether files can be written in a folder, tried without leaving anything behind."""
import errno
import os
import tempfile

NO_TMPFILE = (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL)   # O_TMPFILE unsupported there


def try_writing(folder) -> None:
    """Create a file in folder and remove it (the only sure test: root, /proc, network file
    systems); OSError if that fails.  The file is an unnamed O_TMPFILE where the file system
    has them, so that a signal at any moment leaves nothing in the folder; else a named
    temporary file, removed in a ``finally``."""
    try:
        fd = os.open(folder, os.O_TMPFILE | os.O_WRONLY, 0o600)
    except OSError as exc:
        if exc.errno not in NO_TMPFILE:
            raise
    else:
        os.close(fd)
        return
    fd, probe = tempfile.mkstemp(dir=folder, prefix=".detune-sim-probe-")
    try:
        os.close(fd)
    finally:
        os.unlink(probe)
