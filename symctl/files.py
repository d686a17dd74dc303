"""Atomic output files: one writer for every file symctl creates.

An output appears whole or not at all: it is written to a temporary file with a
unique name in the target's directory (``.<name>.<random>.symctl-tmp``), flushed,
given the permissions a plain ``open()`` would give (0666 minus the umask; the
temporary file alone is 0600), then renamed over the target.  On any failure the
temporary file is removed and the old target is left as it was.  A target that
exists but is not a regular file (a device, a FIFO, a directory) is refused:
renaming over it would replace it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from symctl.errors import BadInput

TEMP_SUFFIX = ".symctl-tmp"
"""Every temporary output file ends so (recognisable, e.g. after a SIGKILL)."""


def cache_root() -> Path:
    """Where symctl keeps what it can always recompute (generated modules and their machine
    code, proofs): ``$SYMCTL_CACHE_DIR``, else ``~/.cache/symctl``."""
    root = os.environ.get("SYMCTL_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "symctl"


def _umask() -> int:
    """The process umask, read without changing it where /proc allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_target(path: str | Path) -> Path:
    """`path` as a Path, or BadInput if it exists and is not a regular file."""
    target = Path(path)
    if target.exists() and not target.is_file():
        raise BadInput(f"{target}: exists and is not a regular file (a directory, device or "
                       "FIFO); choose another output path")
    return target


def check_output(path: str | Path, option: str = "--output") -> Path:
    """`path` as a Path, or BadInput (naming `option`) if it cannot be written.

    Refused: a directory, a path under something that is not a directory, a directory
    without write permission, and whatever `check_target` refuses.  Call it before any
    expensive work, so that a run is not lost to an unwritable output.
    """
    target = Path(path)
    problem = ""
    if target.is_dir():
        problem = "is a directory; give a file name such as out.h5"
    else:
        parent = target.absolute().parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            problem = f"cannot be created: {parent} is not a directory"
        elif not os.access(parent, os.W_OK | os.X_OK):
            problem = f"cannot be written: no permission to write in {parent}"
    if problem:
        raise BadInput(f"{option} {target}: {problem}")
    return check_target(target)


def refuse_inputs(target: Path, inputs: list[str | Path], option: str = "--output") -> None:
    """BadInput if `target` is one of the `inputs` of the command (the same file, whatever
    the spelling of the path): writing would replace what was read."""
    for source in inputs:
        try:
            same = Path(source).exists() and target.exists() and os.path.samefile(source, target)
        except OSError:
            same = False
        if same:
            raise BadInput(f"{option} {target}: this is the input file {source}; writing would "
                           "replace it: choose another output name")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` atomically."""
    target = check_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=TEMP_SUFFIX)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """`open(path, mode)` for writing, atomically (see `atomic_path`)."""
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


def write_text(path: str | Path, text: str) -> None:
    """Write `text` to `path` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
