"""Run `detune-sim` in a forked child whose effective uid is nobody's (65534): the tests run as
root, and /root, where the interpreter lives, is closed to nobody, so the child is forked with
everything imported rather than started afresh."""
import os
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def open_folder():
    """A folder in /tmp that nobody may write (pytest's tmp_path is root's only); removed after."""
    folder = Path(tempfile.mkdtemp(prefix="detune-nobody-", dir="/tmp"))
    os.chmod(folder, 0o777)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main_as_nobody(argv, log: Path) -> tuple:
    """(exit status, stderr) of detune_sim.cli.main(argv) run as nobody, stderr kept in log."""
    import detune_sim.cli as cli
    import detune_sim.run  # noqa: F401 - what `run` imports before its checks
    pid = os.fork()
    if pid == 0:                                            # the child: never returns
        code = 99
        try:
            sys.stderr = open(log, "w")                     # (pytest captures sys.stderr)
            if os.geteuid() == 0:
                os.seteuid(65534)
            code = cli.main([str(a) for a in argv])
        finally:
            sys.stderr.flush()
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status), log.read_text()
