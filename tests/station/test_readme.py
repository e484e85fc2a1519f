"""The README's examples run as written: every shell block marked `<!-- readme-test -->` is run by bash, in order,
in a scratch folder that holds the checkout's `sims/`, `models/` and `scripts/` and a `./run` that stands in for
the real one with short runs (each sim gets `--duration 0.05 --output-folder out --quiet` appended: the examples'
meaning, a fraction of their time)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.station.meshcat_recording import screenshot_tool

ROOT = Path(__file__).resolve().parents[2]
MARK = "<!-- readme-test -->"


def readme_blocks() -> list[str]:
    """The marked shell blocks of README.md, in order."""
    text = (ROOT / "README.md").read_text()
    return re.findall(re.escape(MARK) + r"\s*```bash\n(.*?)```", text, flags=re.DOTALL)


# The real ./run's commands (see ./run), for a scratch folder whose sims/, models/, scripts/ are the checkout's.
SHIM = textwrap.dedent(
    """\
    #!/usr/bin/env bash
    set -euo pipefail
    short=(--duration 0.05 --output-folder out --quiet)
    cmd="$1"; shift
    case "$cmd" in
      sim)      exec "$PYTHON" sims/hybrid_force.py "$@" "${short[@]}" ;;
      demo)     exec "$FLEXDRAKE" demo "$@" ;;
      estimate) exec "$FLEXDRAKE" estimate "$@" ;;
      sweep)    exec "$FLEXDRAKE" sweep "$@" ;;
      suite)    exec "$FLEXDRAKE" suite "$@" ;;
      python)   script="$1"; shift
                case "$script" in
                  sims/*) exec "$PYTHON" "$script" "$@" "${short[@]}" ;;
                  *)      exec "$PYTHON" "$script" "$@" ;;
                esac ;;
      *) echo "test_readme: ./run $cmd is not runnable here" >&2; exit 2 ;;
    esac
    """
)


def test_the_readme_marks_its_examples():
    blocks = readme_blocks()
    assert len(blocks) >= 5
    commands = "\n".join(blocks)
    for needed in ("--scenario ", "--scenario-name", "link: {file:", "./run estimate", "--meshcat", "screenshot",
                   "./run suite", "--controller", "./run sweep"):  # fmt: skip
        assert needed in commands, needed


@pytest.mark.slow
def test_the_readme_examples_run(tmp_path):
    for name in ("sims", "models", "scripts"):
        (tmp_path / name).symlink_to(ROOT / name)
    run = tmp_path / "run"
    run.write_text(SHIM)
    run.chmod(0o755)
    env = dict(os.environ, PYTHON=sys.executable, FLEXDRAKE=str(Path(sys.executable).with_name("flexdrake")))
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("DRAKE_ALLOW_NETWORK", "none")
    has_chromium = screenshot_tool().chromium() is not None
    for k, block in enumerate(readme_blocks()):
        if "recording_screenshot.py" in block and not has_chromium:
            block = "\n".join(line for line in block.splitlines() if "recording_screenshot.py" not in line)
        done = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", block], cwd=tmp_path, env=env, capture_output=True, text=True,
            timeout=300,
        )  # fmt: skip
        assert done.returncode == 0, f"README block {k + 1} failed:\n{block}\n--- stderr:\n{done.stderr[-3000:]}"
        if "--meshcat" in block:
            assert "watch the run live at http://localhost:" in done.stderr
    outputs = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"hybrid_force", "hybrid_force_noisy", "static_load", "arm_motion", "my_press", "my_link_run", "suite",
            "suite_mine", "noise"} <= outputs  # fmt: skip
    assert (tmp_path / "out" / "suite" / "scorecard.md").is_file() and (
        tmp_path / "out" / "noise" / "results.csv"
    ).is_file()
    if has_chromium:
        assert (tmp_path / "shot.png").stat().st_size > 10_000
