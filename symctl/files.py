"""Output and input files: one writer for every file symctl creates, one guard for every
file it reads.

An output appears whole or not at all: it is written to a temporary file with a
unique name in the target's directory (``.<name>.<pid>.<random>.symctl-tmp``), given
the permissions a plain ``open()`` would give (0666 minus the umask; the temporary file
alone is 0600), then renamed over the target.  On any failure the temporary file is
removed and the old target is left as it was; a failure of the system (disk full, file
too large, read-only file system, no permission) is a `BadInput` naming the target
("no space left writing X").  A temporary file left by a killed process (SIGKILL leaves
no chance to clean up) is recognised by its name and removed by the next write to the
same target, once the process named in it is gone: concurrent writers each keep their
own temporary file, so the target is always one writer's whole output.  A target that
exists but is not a regular file (a device, a FIFO, a directory) is refused: renaming
over it would replace it.

Inputs (problem files, controller and trajectory files) must be regular files: a FIFO
would block a read forever and ``/dev/zero`` never ends (`check_input`), and a file is
read only up to a size limit (`read_limited`).
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from symctl.errors import BadInput

TEMP_SUFFIX = ".symctl-tmp"
"""Every temporary output file ends so (recognisable, e.g. after a SIGKILL)."""

_NO_SPACE = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
_NO_SPACE_TEXT = ("errno = 28", "errno = 27", "errno = 122", "No space left", "File too large",
                  "Disk quota")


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


def is_no_space(exc: BaseException) -> bool:
    """Did `exc` come from a full disk, a file size limit or a quota?  h5py reports these
    as OSError or RuntimeError with the C errno in its message."""
    if isinstance(exc, OSError) and exc.errno in _NO_SPACE:
        return True
    return isinstance(exc, OSError | RuntimeError) and any(t in str(exc) for t in _NO_SPACE_TEXT)


def write_error(target: str | Path, exc: BaseException) -> BadInput:
    """The `BadInput` for a system error while writing `target`."""
    if is_no_space(exc):
        return BadInput(f"no space left writing {target} (the disk is full or a file size "
                        "limit was reached); free some space and run again; the old file, if "
                        "any, is unchanged")
    reason = getattr(exc, "strerror", None) or str(exc)
    return BadInput(f"cannot write {target}: {reason}; choose another output path")


def check_target(path: str | Path) -> Path:
    """`path` as a Path, or BadInput if it exists and is not a regular file."""
    target = Path(path)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return target
    except OSError as exc:
        raise BadInput(f"{target}: cannot be used as an output ({exc.strerror})") from None
    if not stat.S_ISREG(mode):
        raise BadInput(f"{target}: exists and is not a regular file (a directory, device or "
                       "FIFO); choose another output path")
    return target


def _probe(directory: Path) -> str:
    """"" if a file can be created in `directory`, else why not (the permission bits do not
    say it for root, nor for read-only file systems or /proc)."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=f".probe.{os.getpid()}.",
                                    suffix=TEMP_SUFFIX)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(name)
    return ""


def check_output(path: str | Path, option: str = "--output") -> Path:
    """`path` as a Path, or BadInput (naming `option`) if it cannot be written.

    Refused: a directory, a path under something that is not a directory, a directory
    without write permission or where no file can be created, and whatever
    `check_target` refuses.  Call it before any expensive work, so that a run is not lost
    to an unwritable output.
    """
    target = Path(path)
    problem = ""
    if target.is_dir():
        problem = "is a directory; give a file name such as out.h5"
    else:
        problem = _check_parent(target.absolute().parent)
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


def check_directory(path: str | Path, option: str = "--output") -> Path:
    """`path` as a directory that files can be written into (created later if missing), or
    BadInput naming `option`."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise BadInput(f"{option} {out}: exists and is not a directory (a directory is written)")
    problem = _check_parent(out.absolute())
    if problem:
        raise BadInput(f"{option} {out}: {problem}")
    return out


def _check_parent(parent: Path) -> str:
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot be created: {parent} is not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot be written: no permission to write in {parent}"
    why = _probe(parent)
    return f"cannot be written: no file can be created in {parent} ({why})" if why else ""


# --- temporary files -------------------------------------------------------------------------

def _temp_prefix(target: Path) -> str:
    return f".{target.name}."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def clean_orphans(target: Path) -> list[Path]:
    """Remove the temporary files of earlier writes to `target` whose process is gone
    (killed before it could clean up); returns what was removed."""
    prefix = _temp_prefix(target)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent if str(target.parent) else "."))
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(TEMP_SUFFIX)):
            continue
        pid_text = name[len(prefix):].split(".", 1)[0]
        if not pid_text.isdigit() or int(pid_text) == os.getpid() or _pid_alive(int(pid_text)):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def _new_temp(target: Path) -> Path:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        clean_orphans(target)
        fd, name = tempfile.mkstemp(dir=target.parent,
                                    prefix=f"{_temp_prefix(target)}{os.getpid()}.",
                                    suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise write_error(target, exc) from None
    os.close(fd)
    return Path(name)


def _commit(tmp: Path, target: Path) -> None:
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, target)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` atomically.

    A system error while writing (OSError, or h5py's RuntimeError for a full disk) becomes
    a `BadInput` naming the target; the temporary file is removed on every failure."""
    target = check_target(path)
    tmp = _new_temp(target)
    try:
        yield tmp
        _commit(tmp, target)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) or (isinstance(exc, RuntimeError) and is_no_space(exc)):
            raise write_error(target, exc) from None
        raise


@contextmanager
def atomic_paths(paths: Sequence[str | Path]) -> Iterator[list[Path]]:
    """`atomic_path` for files that belong together (a C header and its source): all of
    them replace their targets, or none does.  If a rename fails half-way, the targets
    already replaced get their old contents back (kept as hard links until the end)."""
    targets = [check_target(p) for p in paths]
    temps: list[Path] = []
    try:
        temps = [_new_temp(t) for t in targets]
        yield temps
        for tmp in temps:
            os.chmod(tmp, 0o666 & ~_umask())
        _replace_all(temps, targets)
    except BaseException as exc:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise write_error(", ".join(map(str, targets)), exc) from None
        raise


def _replace_all(temps: list[Path], targets: list[Path]) -> None:
    backups: list[Path | None] = []
    for target in targets:
        backup = None
        if target.exists():
            backup = _new_temp(target)
            backup.unlink()
            try:
                os.link(target, backup)
            except OSError:
                backup = None
        backups.append(backup)
    done: list[int] = []
    try:
        for k, (tmp, target) in enumerate(zip(temps, targets, strict=True)):
            os.replace(tmp, target)
            done.append(k)
    except BaseException:
        for k in done:
            backup = backups[k]
            if backup is not None:
                os.replace(backup, targets[k])
            else:
                targets[k].unlink(missing_ok=True)
        raise
    finally:
        for backup in backups:
            if backup is not None:
                backup.unlink(missing_ok=True)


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


def write_texts(files: Sequence[tuple[str | Path, str]]) -> None:
    """Write several texts atomically as a set (`atomic_paths`)."""
    with atomic_paths([p for p, _ in files]) as temps:
        for tmp, (_, text) in zip(temps, files, strict=True):
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())


# --- inputs ----------------------------------------------------------------------------------

def check_input(path: str | Path, what: str = "file", max_bytes: int | None = None) -> Path:
    """`path` as a Path if it is a regular file (of at most `max_bytes`), else BadInput.

    A FIFO would block the read, a device such as /dev/zero never ends, a directory is not
    a file: all are refused before anything is opened."""
    p = Path(path)
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        raise BadInput(f"{p}: no such {what} (check the path)") from None
    except OSError as exc:
        raise BadInput(f"{p}: cannot read the {what} ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise BadInput(f"{p}: is not a regular file (a directory, FIFO or device); give the "
                       f"path of a {what}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise BadInput(f"{p}: the {what} is {st.st_size:,} bytes, more than the "
                       f"{max_bytes:,} bytes allowed")
    return p


def read_limited(path: str | Path, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most `max_bytes` (BadInput otherwise).

    Opened non-blocking and checked again on the open descriptor, so a path swapped for a
    FIFO after `check_input` cannot hang the read."""
    p = check_input(path, what, max_bytes)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise BadInput(f"{p}: cannot read the {what} ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise BadInput(f"{p}: is not a regular file; give the path of a {what}")
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:
            raise BadInput(f"{p}: cannot read the {what} ({exc.strerror})") from None
    if len(data) > max_bytes:
        raise BadInput(f"{p}: the {what} is more than the {max_bytes:,} bytes allowed")
    return data


def read_head(path: str | Path, n: int) -> bytes | None:
    """The first `n` bytes of `path` (to recognise its format), or None if it is not a
    regular file or cannot be read: never blocks on a FIFO nor reads a device (the caller's
    loader then says what is wrong with it)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        regular = stat.S_ISREG(os.fstat(fd).st_mode)
    except OSError:
        regular = False
    if not regular:   # a directory cannot even be wrapped in a file object
        os.close(fd)
        return None
    with os.fdopen(fd, "rb") as fh:
        try:
            return fh.read(n)
        except OSError:
            return None
