"""`./run` sets glibc's tcache_count for everything it launches, and keeps a value the caller chose."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PRINT_TUNABLES = "import os; print(os.environ.get('GLIBC_TUNABLES'))"


@pytest.fixture
def launcher(tmp_path: Path) -> Path:
    """A copy of `./run` beside an already set-up environment (its stamp newer than pyproject.toml), whose `python`
    is this interpreter: the launcher's environment logic runs, its first-use install does not."""
    shutil.copy(ROOT / "run", tmp_path / "run")
    (tmp_path / "pyproject.toml").write_text("")
    bin_dir = tmp_path / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "python").symlink_to(sys.executable)
    stamp = tmp_path / ".venv" / ".flexdrake-installed"
    stamp.write_text("")
    os.utime(tmp_path / "pyproject.toml", (1.0, 1.0))  # older than the stamp: no reinstall
    return tmp_path / "run"


def tunables_seen(launcher: Path, given: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    if given is not None:
        env["GLIBC_TUNABLES"] = given
    done = subprocess.run(
        ["bash", str(launcher), "python", "-c", PRINT_TUNABLES], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.parametrize(
    ("given", "expected"),
    [
        (None, "glibc.malloc.tcache_count=127"),  # unset: the launcher's value
        ("", "glibc.malloc.tcache_count=127"),  # empty: the same
        ("glibc.malloc.mxfast=64", "glibc.malloc.mxfast=64:glibc.malloc.tcache_count=127"),  # the caller's kept
        ("glibc.malloc.tcache_count=7", "glibc.malloc.tcache_count=7"),  # the caller's count wins (glibc's default)
    ],
)
def test_the_launcher_sets_the_allocator_cache(launcher, given, expected):
    assert tunables_seen(launcher, given) == expected
