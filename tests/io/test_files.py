"""`symctl.files`: an output path is checked once, before any work (`check_output`), and
written whole or not at all (`atomic_open`)."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from symctl.errors import BadInput
from symctl.files import TEMP_SUFFIX, atomic_open, check_output, check_target, write_text


def test_a_writable_path_is_returned(tmp_path):
    assert check_output(tmp_path / "out.h5") == tmp_path / "out.h5"
    assert check_output(str(tmp_path / "new" / "deeper" / "out.h5")) == \
        tmp_path / "new" / "deeper" / "out.h5"            # missing folders are created later
    (tmp_path / "old.h5").write_text("x")
    assert check_output(tmp_path / "old.h5") == tmp_path / "old.h5"   # replaced later


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(BadInput, match=re.escape(f"--output {tmp_path}: is a directory; give "
                                                 "a file name")):
        check_output(tmp_path)
    with pytest.raises(BadInput, match=re.escape(f"--json {tmp_path}: is a directory")):
        check_output(tmp_path, "--json")


def test_a_path_under_a_file_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(BadInput, match=re.escape(f"cannot be created: {blocker} is not a "
                                                 "directory")):
        check_output(blocker / "sub" / "out.h5")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_a_read_only_directory_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.raises(BadInput, match="no permission to write in"):
            check_output(locked / "out.h5")
    finally:
        locked.chmod(stat.S_IRWXU)


def test_a_fifo_is_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(BadInput, match="exists and is not a regular file"):
        check_output(fifo)
    with pytest.raises(BadInput, match="exists and is not a regular file"):
        check_target(fifo)


def test_writes_are_whole_or_nothing(tmp_path):
    target = tmp_path / "a.txt"
    write_text(target, "one\n")
    with pytest.raises(RuntimeError), atomic_open(target) as fh:
        fh.write("two\n")
        raise RuntimeError("interrupted")
    assert target.read_text() == "one\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    assert not list(Path(tmp_path).glob(f"*{TEMP_SUFFIX}"))


def test_every_writer_gives_the_umask_permissions(tmp_path):
    """HDF5, CSV, JSON, PNG, C, SCOTS, YAML: what a plain open() would give (0666 minus the
    umask), not the 0600 of a temporary file."""
    import symctl
    from symctl.app.batch import junit_xml, run_batch
    from symctl.app.starter import write_starter

    old = os.umask(0o027)
    try:
        rooms = write_starter("rooms", tmp_path / "rooms.yaml")
        prob = symctl.load_problem(rooms)
        ctl = symctl.synthesize(prob, "overlapping")
        written = [rooms, ctl.save(tmp_path / "c.h5")]
        run = symctl.simulate(ctl, runs=2, steps=3)
        from symctl.use.simulate import trajectory_meta, write_trajectories

        for name in ("t.csv", "t.json"):
            write_trajectories(tmp_path / name, run, trajectory_meta(ctl))
            written.append(tmp_path / name)
        for fmt in ("c", "json", "scs"):
            written += [Path(p) for p in symctl.export(ctl, fmt, tmp_path / "out").files]
        written.append(Path(symctl.plot(ctl, tmp_path / "d.png").path))
        write_text(tmp_path / "j.xml", junit_xml(run_batch([str(rooms)])))
        written.append(tmp_path / "j.xml")
    finally:
        os.umask(old)
    assert len(written) == 10   # starter, HDF5, CSV, JSON, C + header, JSON, SCOTS, PNG, XML
    for path in written:
        assert stat.S_IMODE(path.stat().st_mode) == 0o640, path
