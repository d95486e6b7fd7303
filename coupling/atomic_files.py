"""Atomic output files: write to a hidden temporary file in the same folder, then rename it
over the final name.

Contract of `atomic_write(path)`:
- the final name holds either its previous content or the complete new file, never a part
  (os.replace is atomic on one file system), whatever happens to the writing process;
  `sync=True` also fsyncs the data before the rename, so that a machine crash or power cut
  cannot leave an empty file under the final name either (the checkpoint, which a restart
  trusts; each fsync costs milliseconds, too much for frequent files such as rock frames);
- a symbolic link planted at the final name is replaced, not followed (rename replaces the
  link itself); the temporary file is created with O_EXCL | O_NOFOLLOW, so it cannot be a
  link either;
- the temporary file is removed on every exit path that runs Python code: normal end, an
  exception, SIGINT (KeyboardInterrupt) and SIGTERM (while the write is open a SIGTERM with
  the default action raises `Terminated`, a SystemExit with status 143, instead of killing
  the process). Only SIGKILL or a power cut can leave one behind; its name matches
  `TEMP_PATTERN` (`.<name>.tmp-<pid>-<8 hex>[.xdmf|.h5]`) and `remove_stale_temps` deletes
  such files (rockfall does it before a restart and on --overwrite).

`open_new(path)` opens a file that must not exist yet (O_CREAT | O_EXCL | O_NOFOLLOW): for
the row-by-row CSV tables, which are not atomic by design (a run that stops keeps its rows).
"""
import contextlib
import os
import re
import secrets
import signal
import threading

TEMP_PATTERN = re.compile(r"^\..+\.tmp-\d+-[0-9a-f]{8}(\.xdmf|\.h5)?$")
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class Terminated(SystemExit):
    """SIGTERM arrived while an atomic write was open (exit status 128 + 15)."""

    def __init__(self):
        super().__init__(143)


def temp_name(path, suffix=""):
    """A fresh hidden temporary path next to `path` (matches TEMP_PATTERN)."""
    d, base = os.path.split(os.fspath(path))
    return os.path.join(d, f".{base}.tmp-{os.getpid()}-{secrets.token_hex(4)}{suffix}")


@contextlib.contextmanager
def sigterm_raises():
    """While the block runs, a SIGTERM with the default action raises Terminated (so finally
    blocks clean up) instead of ending the process at once. No-op off the main thread or when
    someone else handles SIGTERM (the run loop's handler stops at a step boundary)."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def handler(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _remove(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


@contextlib.contextmanager
def atomic_write(path, mode="wb", sync=False):
    """`with atomic_write(p) as f: f.write(...)`; mode "wb" or "w" (text, LF, UTF-8); sync:
    fsync before the rename (module docstring)."""
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write: mode {mode!r} (use 'wb' or 'w')")
    path = os.fspath(path)
    with sigterm_raises():
        tmp = temp_name(path)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o666)
        try:
            with (os.fdopen(fd, "wb") if mode == "wb" else
                  os.fdopen(fd, "w", encoding="utf-8", newline="\n")) as f:
                yield f
                f.flush()
                if sync:
                    os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            _remove(tmp)
            raise


def write_bytes(path, data):
    with atomic_write(path, "wb") as f:
        f.write(data)


def write_text(path, text):
    with atomic_write(path, "w") as f:
        f.write(text)


def open_new(path, mode="w"):
    """A new file at `path` (error if anything, also a symbolic link, is there); text mode
    writes LF line endings."""
    fd = os.open(os.fspath(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o666)
    return os.fdopen(fd, mode, newline="") if "b" not in mode else os.fdopen(fd, mode)


def open_existing(path, mode="r+b"):
    """An existing regular file, not through a symbolic link (ELOOP if `path` is one)."""
    flags = os.O_RDWR if "+" in mode else (os.O_WRONLY if "w" in mode or "a" in mode else os.O_RDONLY)
    if "a" in mode:
        flags |= os.O_APPEND
    fd = os.open(os.fspath(path), flags | _NOFOLLOW)
    return os.fdopen(fd, mode, newline="") if "b" not in mode else os.fdopen(fd, mode)


def remove_stale_temps(folder):
    """Delete the temporary files an atomic write killed outright left in `folder` (only
    entries of `folder` itself whose names match TEMP_PATTERN; links are unlinked, never
    followed). Returns their names."""
    gone = []
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        return gone
    for e in entries:
        if TEMP_PATTERN.match(e.name) and not e.is_dir(follow_symlinks=False):
            _remove(e.path)
            gone.append(e.name)
    return gone
