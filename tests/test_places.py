"""places.try_writing: a folder's writability tried without leaving anything behind."""
import errno
import os

import pytest

from detune_sim import places


def test_a_writable_folder_is_left_empty(tmp_path):
    places.try_writing(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_folder_that_cannot_be_written_raises():
    with pytest.raises(OSError):
        places.try_writing("/proc")          # no regular files there, not even for root


@pytest.fixture
def no_tmpfile(monkeypatch):
    """A file system without O_TMPFILE (the named-file fallback)."""
    real_open = os.open

    def open_(path, flags, *args):
        if flags & os.O_TMPFILE == os.O_TMPFILE:
            raise OSError(errno.EOPNOTSUPP, "Operation not supported")
        return real_open(path, flags, *args)
    monkeypatch.setattr(places.os, "open", open_)


def test_without_o_tmpfile_the_named_probe_is_removed(tmp_path, no_tmpfile):
    places.try_writing(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_in_the_named_probe_leaves_nothing(tmp_path, no_tmpfile, monkeypatch):
    real_close = os.close

    def interrupted(fd):
        real_close(fd)
        raise KeyboardInterrupt
    monkeypatch.setattr(places.os, "close", interrupted)
    with pytest.raises(KeyboardInterrupt):
        places.try_writing(tmp_path)
    assert list(tmp_path.iterdir()) == []
