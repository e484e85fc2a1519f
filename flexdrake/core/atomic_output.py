"""Outputs that are complete or absent, and never replace what they should not: one helper for the `flexdrake`
command line (`atomic_text_output`) and the simulations' result folders (`atomic_folder`, under
`flexdrake.station.run_support.RunOutputs`). Standard library only.

- A regular file (or a new name) is written to a temporary file in the same folder, fsynced, and renamed onto the
  name when complete (then the folder is fsynced); a failure, Ctrl-C, SIGTERM or SIGHUP deletes the temporary file
  and leaves the previous file as it was. A symbolic link is written through: its target file is replaced, in the
  target's folder, and the link stays. An existing file keeps its permission bits (and, where allowed, its owner);
  a new one gets the umask's default mode (0644 with umask 022).
- A device, FIFO or socket (`/dev/null`, a named pipe, a terminal) and `/dev/stdout`, `/dev/stderr`, `/dev/fd/N`,
  `/proc/self/fd/N` are written directly: no temporary file, no rename (the node stays what it is).
- A result folder is written as a temporary folder next to the target and swapped in when complete; only that
  temporary folder and the previous result it replaces are ever removed. Finished folders get the umask's default
  mode (0755 with umask 022), not `tempfile.mkdtemp`'s 0700.

Termination: while an output is open, SIGTERM and SIGHUP (where they still have their default action, in the main
thread) raise `SystemExit(128 + signal)` instead of killing the process, so that the clean-up runs; the renames and
the clean-up themselves hold signals back until they are done. Error messages name the caller's path, never the
temporary file.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import threading
import typing
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "FOLDER_NAME_RULE",
    "OutputError",
    "atomic_folder",
    "atomic_text_output",
    "check_result_folder",
    "default_mode",
    "folder_name_problem",
]

FOLDER_NAME_RULE = (
    "a plain folder name: not empty, no '/' or '\\', not '.' or '..' nor starting with '.' or '-', "
    "no control characters, at most 200 bytes"
)
"""What `folder_name_problem` accepts (scenario names, the simulations' result folders)."""


class OutputError(OSError):
    """An output that cannot be written; the message (one line) names the caller's path."""


def check_result_folder(target: str | os.PathLike, *, marker: str, option: str = "-o") -> None:
    """Raises ValueError (one line, naming `option` and the path) unless `target` may receive a result folder that
    `atomic_folder` will put in place: absent, an empty folder, or a previous result of the same kind (it holds the
    file `marker`, e.g. "sweep.json"); not a symbolic link, not the working folder or one of its parents; and its
    parent can be created and written. Call it before the work and again just before the swap: the only folder a
    command replaces is its own earlier output."""
    target = Path(target)
    where = f"{option} {str(target)!r}"
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        raise ValueError(f"{where}: exists and is not a folder (or is a link); refusing to replace it")
    resolved = target.resolve()
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise ValueError(f"{where}: is the working folder or one of its parents; expected a folder for the results")
    if target.is_dir() and any(target.iterdir()) and not (target / marker).is_file():
        raise ValueError(
            f"{where}: holds files and no {marker}, so it is not a previous result; expected a new folder (or a "
            "previous result of this command, which is replaced)"
        )
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{where}: cannot create its parent folder ({_reason(e)})") from None
    if not os.access(target.parent, os.W_OK | os.X_OK):
        raise ValueError(f"{where}: its parent folder {str(target.parent)!r} is not writable")


def folder_name_problem(name: object) -> str | None:
    """None if `name` is a plain folder name (`FOLDER_NAME_RULE`), else which part of the rule it breaks.

    Leading '.': hidden, and the temporaries are `.{name}.*`; leading '-': shell commands take it for an option
    (`rm -r -x`)."""
    if not isinstance(name, str):
        return f"it is a {type(name).__name__}, not a string"
    if not name:
        return "it is empty"
    if name in (".", ".."):
        return f"{name!r} is not a folder of its own"
    if "/" in name or "\\" in name:
        return "it contains a path separator"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "it contains a control character"
    if name[0] in ".-":
        return f"it starts with {name[0]!r}"
    if len(name.encode("utf-8", "surrogateescape")) > 200:
        return "it is longer than 200 bytes"
    return None


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask is the only portable way, and sets it for all threads)
        with open("/proc/self/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def default_mode(*, folder: bool = False) -> int:
    """The mode a new file (0o666) or folder (0o777) gets from the current umask."""
    return (0o777 if folder else 0o666) & ~_umask()


# Termination handling, shared by all outputs open at once (only the main thread can set signal handlers).
_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
_state = {"depth": 0, "deferring": 0, "pending": None, "saved": {}}


def _raise_for(signum: int) -> typing.NoReturn:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


def _handler(signum: int, frame: object) -> None:
    if _state["deferring"]:
        if _state["pending"] is None:
            _state["pending"] = signum
        return
    _raise_for(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def _terminable() -> Iterator[None]:
    """For the block: SIGTERM/SIGHUP with their default action raise SystemExit(128 + signal), and Ctrl-C (with
    Python's default handler) KeyboardInterrupt, so that clean-ups run; `_deferred_signals` holds them back."""
    main = _in_main_thread()
    if main:
        if _state["depth"] == 0:
            saved = {}
            for s in (*_TERMINATING, signal.SIGINT):
                current = signal.getsignal(s)
                default = signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL
                if current is default:
                    saved[s] = current
                    signal.signal(s, _handler)
            _state["saved"] = saved
        _state["depth"] += 1
    try:
        yield
    finally:
        if main:
            _state["depth"] -= 1
            if _state["depth"] == 0:
                for s, previous in _state["saved"].items():
                    signal.signal(s, previous)
                _state["saved"] = {}


@contextlib.contextmanager
def _deferred_signals() -> Iterator[None]:
    """A signal that arrives in the block takes effect when the block ends (renames and clean-ups complete)."""
    if not _in_main_thread():
        yield
        return
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1
        if _state["deferring"] == 0 and _state["pending"] is not None:
            signum, _state["pending"] = _state["pending"], None
            _raise_for(signum)


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def _fsync_folder(folder: str | Path) -> None:
    """Makes a rename in `folder` durable (best effort: some file systems cannot fsync a folder)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class _NamedSink(io.FileIO):
    """A file descriptor whose write errors name the caller's path (called per buffer flush, not per line)."""

    def __init__(self, fd: int, label: str):
        super().__init__(fd, "w", closefd=True)
        self._label = label

    def write(self, b) -> int:  # type: ignore[override]
        try:
            return super().write(b)
        except BrokenPipeError:  # the reader has gone (`... | head`): not an error of the file
            raise
        except OSError as e:
            raise OutputError(f"{self._label}: cannot write ({_reason(e)})") from None


def _text_file(fd: int, label: str, encoding: str) -> typing.TextIO:
    return io.TextIOWrapper(io.BufferedWriter(_NamedSink(fd, label)), encoding=encoding, newline="")


_FD_PATH = re.compile(r"/dev/(?:(stdout)|(stderr)|fd/(\d+))|/proc/self/fd/(\d+)")


def _descriptor_of(path: str) -> int | None:
    """The file descriptor a path such as /dev/stdout or /dev/fd/3 names, else None."""
    m = _FD_PATH.fullmatch(path)
    if m is None:
        return None
    if m.group(1):
        return 1
    if m.group(2):
        return 2
    return int(m.group(3) or m.group(4))


@contextlib.contextmanager
def _direct(fd: int, label: str, encoding: str) -> Iterator[typing.TextIO]:
    f = _text_file(fd, label, encoding)
    try:
        yield f
    except BaseException:
        _close_quietly(f)
        raise
    f.close()


def _close_quietly(f: typing.TextIO) -> None:
    """Closes `f` on a failure path: an error of its last flush must not hide the failure itself."""
    with contextlib.suppress(OSError, ValueError):
        f.close()


@contextlib.contextmanager
def atomic_text_output(path: str | os.PathLike | None, *, encoding: str = "utf-8") -> Iterator[typing.TextIO]:
    """A text file (newline="") for the block's output at `path`: standard output for None or "-"; a device,
    FIFO or file-descriptor path written directly; else a temporary file renamed onto the (symlink-resolved) path
    when the block completes and deleted if it raises (see the module docstring).

    Raises:
        OutputError: the output cannot be created or written (the message names `path`).
    """
    if path is None or os.fspath(path) == "-":
        yield sys.stdout
        return
    label = os.fspath(path)
    if not label or label.endswith(os.sep):
        raise OutputError(f"{label!r}: expected a file name")
    number = _descriptor_of(label)
    if number is not None:
        try:
            fd = os.dup(number)
        except OSError as e:
            raise OutputError(f"{label}: cannot write ({_reason(e)})") from None
        with _direct(fd, label, encoding) as f:
            yield f
        return
    try:
        st: os.stat_result | None = os.stat(label)  # follows symbolic links
    except FileNotFoundError:
        st = None  # a new file, or a symbolic link to one still to be made
    except OSError as e:
        raise OutputError(f"{label}: cannot write ({_reason(e)})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{label}: is a folder; expected a file name")
    if st is not None and not stat.S_ISREG(st.st_mode):  # a device, FIFO or socket: write to it as it is
        try:
            fd = os.open(label, os.O_WRONLY | getattr(os, "O_NOCTTY", 0))
        except OSError as e:
            raise OutputError(f"{label}: cannot write ({_reason(e)})") from None
        with _direct(fd, label, encoding) as f:
            yield f
        return
    real = Path(os.path.realpath(label))  # through symbolic links: the target is replaced, the link stays
    with _terminable():
        tmp: str | None = None
        committed = False
        try:
            with _deferred_signals():
                try:
                    fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=real.parent)
                except OSError as e:
                    raise OutputError(f"{label}: cannot create a file in {str(real.parent)!r} ({_reason(e)})") from None
            try:
                if st is not None and (st.st_uid, st.st_gid) != (os.geteuid(), os.getegid()):
                    with contextlib.suppress(OSError):  # keep the owner where allowed (root, or one's own group)
                        os.fchown(fd, st.st_uid, st.st_gid)
                os.fchmod(fd, stat.S_IMODE(st.st_mode) if st is not None else default_mode())
                f = _text_file(fd, label, encoding)
            except BaseException:
                os.close(fd)
                raise
            try:
                yield f
                f.flush()
                try:
                    os.fsync(f.fileno())  # the data on disk before the name points at it
                except OSError as e:
                    raise OutputError(f"{label}: cannot write ({_reason(e)})") from None
            except BaseException:
                _close_quietly(f)
                raise
            f.close()
            with _deferred_signals():
                try:
                    os.replace(tmp, real)
                except OSError as e:
                    raise OutputError(f"{label}: cannot replace the file ({_reason(e)})") from None
                committed = True
            _fsync_folder(real.parent)
        finally:
            if tmp is not None and not committed:
                with _deferred_signals(), contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)


@contextlib.contextmanager
def atomic_folder(target: str | os.PathLike) -> Iterator[Path]:
    """Yields a new, empty temporary folder next to `target`; when the block completes it replaces `target` (two
    renames, signals held back between them: the previous result aside, the new one in, the previous one deleted),
    and if the block raises (or Ctrl-C, SIGTERM, SIGHUP) it is deleted and `target` is left as it was. Only a missing
    `target` or a real folder (not a symbolic link) is replaced. A process killed outright (SIGKILL) between the two
    renames leaves the previous result as `.{name}.old.*` next to the target.

    Raises:
        OutputError: `target` exists and is not a folder, or the folders cannot be made or renamed.
    """
    target = Path(target)
    label = str(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{label}: cannot create the folder {str(target.parent)!r} ({_reason(e)})") from None
    _check_replaceable(target)  # before the run, not only after it
    with _terminable():
        tmp: Path | None = None
        old: Path | None = None
        committed = False
        try:
            with _deferred_signals():
                try:
                    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
                except OSError as e:
                    raise OutputError(
                        f"{label}: cannot create a folder in {str(target.parent)!r} ({_reason(e)})"
                    ) from None
            yield tmp
            os.chmod(tmp, default_mode(folder=True))  # mkdtemp's 0700 would hide the results from everyone else
            with _deferred_signals():
                if os.path.lexists(target):
                    _check_replaceable(target)
                    # An empty folder of a unique name, which the rename atomically replaces by the old result.
                    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
                    try:
                        os.rename(target, old)
                    except OSError as e:
                        os.rmdir(old)
                        old = None
                        raise OutputError(f"{label}: cannot move the previous result aside ({_reason(e)})") from None
                try:
                    os.rename(tmp, target)
                except OSError as e:
                    if old is not None:
                        os.rename(old, target)
                        old = None
                    raise OutputError(f"{label}: cannot rename the new result into place ({_reason(e)})") from None
                committed = True
            _fsync_folder(target.parent)
        finally:
            with _deferred_signals():
                if tmp is not None and not committed:
                    shutil.rmtree(tmp, ignore_errors=True)
                if old is not None and committed:
                    shutil.rmtree(old, ignore_errors=True)


def _check_replaceable(target: Path) -> None:
    if os.path.lexists(target) and (target.is_symlink() or not target.is_dir()):
        kind = "a symbolic link" if target.is_symlink() else "not a folder"
        raise OutputError(f"{target}: exists and is {kind}; refusing to replace it with a result folder")
