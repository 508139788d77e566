"""foamfx.io.atomic.BackgroundSync: files appear complete, in order, and errors reach the caller."""

import threading

import pytest

from foamfx.io.atomic import BackgroundSync


def temporaries(folder):
    return list(folder.glob(".*.tmp*"))


def test_files_appear_in_the_order_written_and_only_when_complete(tmp_path):
    gate = threading.Event()
    sync = BackgroundSync(depth=4)

    def slow(f):
        f.write(b"first half ")
        assert gate.wait(30)
        f.write(b"second half")

    sync.write(tmp_path / "a.bin", slow)
    with sync.open(tmp_path / "b.bin") as f:  # filled here, at once
        f.write(b"b")
    sync.write(tmp_path / "manifest.json", lambda f: f.write("{}"), mode="w")
    # a is half written: neither it nor the files written after it may be visible yet
    assert not any((tmp_path / n).exists() for n in ("a.bin", "b.bin", "manifest.json"))
    gate.set()
    sync.wait()
    assert (tmp_path / "a.bin").read_bytes() == b"first half second half"
    assert (tmp_path / "b.bin").read_bytes() == b"b"
    assert (tmp_path / "manifest.json").read_text() == "{}"
    assert not temporaries(tmp_path)


def test_a_failed_write_leaves_no_file_and_is_raised(tmp_path):
    sync = BackgroundSync()
    (tmp_path / "a.bin").write_bytes(b"old")

    def broken(f):
        f.write(b"partial")
        raise OSError("disk full")

    sync.write(tmp_path / "a.bin", broken)
    with pytest.raises(OSError, match="disk full"):
        sync.wait()
    assert (tmp_path / "a.bin").read_bytes() == b"old"  # the previous complete file survives
    assert not temporaries(tmp_path)
    sync.write(tmp_path / "a.bin", lambda f: f.write(b"new"))  # the error was reported once
    sync.wait()
    assert (tmp_path / "a.bin").read_bytes() == b"new"
