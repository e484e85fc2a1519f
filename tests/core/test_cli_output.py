"""`flexdrake estimate -o` loses nothing: symbolic links are written through, devices and FIFOs directly, files
replaced atomically (fsynced, keeping their permissions, new ones with the umask's mode), no temporary file left
after an error, Ctrl-C or SIGTERM, and messages name the user's path."""

import contextlib
import csv
import errno
import io
import os
import signal
import stat
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from flexdrake.core import atomic_output
from flexdrake.core.cli import main
from flexdrake.core.gauge_log import OUTPUT_COLUMNS
from flexdrake.core.paper_study import paper_load_solution
from flexdrake.core.params import FlexibleLinkParams
from tests.core.cli_logs import HEADER, LINK, PLAIN, umask
from tests.signals import ctrl_c_as_from_a_terminal, python_default_ctrl_c

CLI = [sys.executable, "-m", "flexdrake.core.cli"]


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> str:
    """A three-row log of the paper's 1.357 kg load case."""
    eps = paper_load_solution(FlexibleLinkParams.paper_link(), 1.357).strains().ravel()
    path = tmp_path_factory.mktemp("log") / "in.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        w.writerows([[k, *eps] for k in range(3)])
    return str(path)


@pytest.fixture(scope="module")
def expected(log, tmp_path_factory) -> bytes:
    """What `estimate` writes for `log`."""
    out = tmp_path_factory.mktemp("expected") / "out.csv"
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(out)]) == 0
    content = out.read_bytes()
    assert content.startswith(",".join(OUTPUT_COLUMNS).encode() + b"\n") and content.count(b"\n") == 4
    return content


def _names(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_symbolic_link_is_written_through_to_its_target(tmp_path, log, expected):
    # Before: the link itself was replaced by a regular file (mode 0600) and the target kept its old content.
    (tmp_path / "data").mkdir()
    (tmp_path / "links").mkdir()
    target = tmp_path / "data" / "estimates.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    link = tmp_path / "links" / "latest.csv"
    link.symlink_to(os.path.relpath(target, link.parent))
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == os.path.relpath(target, link.parent)
    assert target.read_bytes() == expected and stat.S_IMODE(target.stat().st_mode) == 0o640
    assert _names(tmp_path / "data") == ["estimates.csv"] and _names(tmp_path / "links") == ["latest.csv"]
    # A dangling link: its target is created (the link stays a link).
    dangling = tmp_path / "links" / "next.csv"
    dangling.symlink_to("../data/next.csv")
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(dangling)]) == 0
    assert dangling.is_symlink() and (tmp_path / "data" / "next.csv").read_bytes() == expected


def test_a_fifo_is_written_directly(tmp_path, log, expected):
    # Before: the FIFO was replaced by a regular file, and its reader waited forever.
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()))
    reader.start()
    try:
        assert main(["estimate", *PLAIN, LINK, log, "-o", str(fifo)]) == 0
    finally:
        if reader.is_alive() and not received:
            with contextlib.suppress(OSError), open(fifo, "wb", opener=lambda p, f: os.open(p, f | os.O_NONBLOCK)):
                pass
        reader.join(10)
    assert received == [expected]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and _names(tmp_path) == ["pipe"]


def test_devices_are_written_directly_and_stay_devices(tmp_path, log):
    # Before, as root: `-o /dev/null` replaced the system's /dev/null by a regular file. First a null device of
    # the test's own (root only); /dev/null itself only once that has shown that devices are not replaced.
    if os.geteuid() == 0:
        node = tmp_path / "null"
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        assert main(["estimate", *PLAIN, LINK, log, "-o", str(node)]) == 0
        assert stat.S_ISCHR(os.lstat(node).st_mode) and os.lstat(node).st_rdev == os.makedev(1, 3)
        assert _names(tmp_path) == ["null"]
    before = os.lstat("/dev/null")
    assert main(["estimate", *PLAIN, LINK, log, "-o", "/dev/null"]) == 0
    after = os.lstat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)


def test_write_errors_on_a_device_name_the_path(capsys, log):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    assert main(["estimate", *PLAIN, LINK, log, "-o", "/dev/full"]) == 2
    err = capsys.readouterr().err
    assert err == "flexdrake: error: /dev/full: cannot write (No space left on device)\n"


def test_standard_output_by_dash_by_default_and_by_dev_stdout(tmp_path, log, expected):
    for extra in ([], ["-o", "-"], ["-o", "/dev/stdout"], ["-o", "/dev/fd/1"]):
        run = subprocess.run([*CLI, "estimate", *PLAIN, LINK, log, *extra], capture_output=True)  # stdout is a pipe
        assert (run.returncode, run.stdout, run.stderr) == (0, expected, b""), extra
    # Standard output redirected to a file opened for appending: /dev/stdout appends too (it is not replaced).
    out = tmp_path / "appended.csv"
    out.write_bytes(b"kept\n")
    with open(out, "ab") as f:
        assert subprocess.run([*CLI, "estimate", *PLAIN, LINK, log, "-o", "/dev/stdout"], stdout=f).returncode == 0
    assert out.read_bytes() == b"kept\n" + expected and _names(tmp_path) == ["appended.csv"]


def test_permissions_are_kept_and_new_files_follow_theumask(tmp_path, log, expected):
    # Before: every output was 0600 (tempfile.mkstemp's mode), whatever the file had or the umask said.
    existing = tmp_path / "shared.csv"
    existing.write_text("old\n")
    existing.chmod(0o664)
    for mask, new_mode in ((0o022, 0o644), (0o027, 0o640), (0o002, 0o664)):
        new = tmp_path / f"new{mask:o}.csv"
        with umask(mask):
            assert main(["estimate", *PLAIN, LINK, log, "-o", str(new)]) == 0
            assert main(["estimate", *PLAIN, LINK, log, "-o", str(existing)]) == 0
        assert stat.S_IMODE(new.stat().st_mode) == new_mode and new.read_bytes() == expected
        assert stat.S_IMODE(existing.stat().st_mode) == 0o664 and existing.read_bytes() == expected
    assert not [n for n in _names(tmp_path) if n.startswith(".")]


def test_the_file_is_fsynced_before_the_rename_and_the_folder_after(tmp_path, log, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        calls.append(("fsync", stat.S_ISDIR(os.fstat(fd).st_mode)))
        real_fsync(fd)

    def replace(src, dst):
        calls.append(("replace", os.path.basename(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(tmp_path / "out.csv")]) == 0
    assert calls == [("fsync", False), ("replace", "out.csv"), ("fsync", True)]


def test_a_failed_write_names_the_users_path_and_leaves_the_previous_file(tmp_path, capsys, log, monkeypatch):
    out = tmp_path / "out.csv"
    out.write_text("previous\n")

    def fsync(fd):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(os, "fsync", fsync)
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(out)]) == 2
    assert capsys.readouterr().err == f"flexdrake: error: {out}: cannot write (Input/output error)\n"
    assert out.read_text() == "previous\n" and _names(tmp_path) == ["out.csv"]
    monkeypatch.undo()
    missing = tmp_path / "no" / "out.csv"
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flexdrake: error: {missing}: cannot create a file in ") and ".tmp" not in err
    assert main(["estimate", *PLAIN, LINK, log, "-o", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"flexdrake: error: {tmp_path}: is a folder; expected a file name\n"
    for name in ("", str(tmp_path / "new") + "/"):
        assert main(["estimate", *PLAIN, LINK, log, "-o", name]) == 2
        assert capsys.readouterr().err == f"flexdrake: error: {name!r}: expected a file name\n"
    assert _names(tmp_path) == ["out.csv"]


def _big_log(path, rows: int) -> None:
    """`rows` rows: one block of 20,000 noisy rows, repeated (time stamps need not increase; quick to write)."""
    rng = np.random.default_rng(7)
    eps = paper_load_solution(FlexibleLinkParams.paper_link(), 1.357).strains().ravel()
    block = io.StringIO()
    np.savetxt(
        block,
        np.column_stack([np.arange(20_000) * 1e-3, eps + 1e-6 * rng.standard_normal((20_000, 12))]),
        delimiter=",",
        fmt="%.9g",
    )
    with open(path, "w") as f:
        f.write(",".join(HEADER) + "\n")
        for _ in range(rows // 20_000):
            f.write(block.getvalue())


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 128 + signal.SIGTERM), (signal.SIGINT, 130)])
def test_no_temporary_file_is_left_after_sigterm_or_ctrl_c(tmp_path, signum, status):
    """A subprocess estimating a large generated log is signalled mid-run, once its temporary file exists: it
    exits with the signal's status, leaving the previous output as it was and no temporary file."""
    src = tmp_path / "big.csv"
    _big_log(src, 600_000)  # ≈ 4 s at today's speed (benchmarks/bench_cli.py: ~150,000 rows/s)
    out = tmp_path / "out.csv"
    out.write_text("previous\n")
    proc = subprocess.Popen(
        [*CLI, "estimate", *PLAIN, LINK, str(src), "-o", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ctrl_c_as_from_a_terminal,
    )
    try:
        deadline = time.monotonic() + 60
        while not [n for n in _names(tmp_path) if n.startswith(".out.csv.")]:
            assert proc.poll() is None and time.monotonic() < deadline, "the run ended before it was signalled"
            time.sleep(0.01)
        time.sleep(0.2)  # well into the writing
        assert proc.poll() is None, "the run ended before it was signalled: make the log larger"
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == status
    assert "Traceback" not in err and err.count("\n") <= 1
    assert out.read_text() == "previous\n" and _names(tmp_path) == ["big.csv", "out.csv"]


def test_termination_handlers_are_only_installed_during_awrite_log(tmp_path):
    with python_default_ctrl_c():  # whatever the suite was started with (tests/signals.py)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        with atomic_output.atomic_text_output(tmp_path / "x.csv") as f:
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
            assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
            f.write("x\n")
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert (tmp_path / "x.csv").read_text() == "x\n"
