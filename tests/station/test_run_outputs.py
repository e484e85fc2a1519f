"""Simulation outputs lose nothing: scenario names are plain folder names (`Scenario.validate`), `RunOutputs`
replaces only a previous result strictly inside the output folder, leaves no temporary folder after an exception or
SIGTERM, and gives its folders the umask's mode."""

import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flexdrake.station.run_support import RunOutputs
from flexdrake.station.scenario import Scenario, load_scenario
from tests.core.cli_logs import umask
from tests.signals import ctrl_c_as_from_a_terminal


def _tree(folder: Path) -> dict[str, str]:
    """{relative path: content ('/' for a folder)} of everything under `folder`."""
    return {str(p.relative_to(folder)): "/" if p.is_dir() else p.read_text() for p in sorted(folder.rglob("*"))}


@pytest.fixture
def runs(tmp_path) -> Path:
    """An output folder holding two earlier runs."""
    out = tmp_path / "out"
    for name in ("static_load", "arm_motion"):
        (out / name).mkdir(parents=True)
        (out / name / "summary.json").write_text(f"{name} before\n")
    return out


@pytest.mark.parametrize(
    ("name", "rule"),
    [
        (".", "'.' is not a folder of its own"),
        ("..", "'..' is not a folder of its own"),
        ("", "it is empty"),
        ("../x", "it contains a path separator"),
        ("a/b", "it contains a path separator"),
        ("/tmp/x", "it contains a path separator"),
        ("a\\b", "it contains a path separator"),
        ("a\0b", "it contains a control character"),
        ("a\nb", "it contains a control character"),
        (".hidden", "it starts with '.'"),
        ("-rf", "it starts with '-'"),
        ("x" * 201, "it is longer than 200 bytes"),
    ],
)
def test_scenario_names_must_be_plain_folder_names(name, rule):
    # Before: "." and "" replaced the whole output folder (deleting the other runs), "../x" wrote outside it.
    with pytest.raises(ValueError) as e:
        Scenario(name=name).validate()
    message = str(e.value)
    assert message.startswith(f"Scenario: name={name!r}; expected a plain folder name: ")
    assert message.endswith(f"({rule})") and "\n" not in message


@pytest.mark.parametrize("name", ["static_load", "run 2", "a.b", "ünïcode", "x" * 200])
def test_plain_names_are_accepted(name):
    Scenario(name=name).validate()


def test_load_scenario_refuses_a_bad_name_before_anything_is_written(tmp_path, runs):
    before = _tree(tmp_path)
    with pytest.raises(ValueError, match=r"^Scenario: name='\.'; expected a plain folder name"):
        load_scenario(data=f"name: .\noutput_folder: {runs}\n")
    # A named entry without its own `name` is called by its key: the key is checked the same way.
    with pytest.raises(ValueError, match=r"^Scenario: name='\.\./x'; .*\(it contains a path separator\)$"):
        load_scenario(data=f"'../x': {{output_folder: {runs}}}\n", scenario_name="../x")
    assert _tree(tmp_path) == before


def test_a_run_replaces_only_its_previous_result(runs):
    with umask(0o022), RunOutputs(runs / "static_load") as folder:
        assert folder.parent == runs and folder.name.startswith(".static_load.")
        (folder / "summary.json").write_text("static_load after\n")
    assert _tree(runs) == {
        "arm_motion": "/",
        "arm_motion/summary.json": "arm_motion before\n",
        "static_load": "/",
        "static_load/summary.json": "static_load after\n",
    }  # the other run kept, no temporary or old folder left
    # Before: 0700 (tempfile.mkdtemp's mode).
    assert stat.S_IMODE((runs / "static_load").stat().st_mode) == 0o755


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o755), (0o027, 0o750), (0o002, 0o775)])
def test_new_result_folders_get_the_umasks_mode(tmp_path, mask, mode):
    with umask(mask):
        with RunOutputs(tmp_path / "out" / "run") as folder:
            (folder / "summary.json").write_text("{}")
        assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == mode  # a created output folder too
    assert stat.S_IMODE((tmp_path / "out" / "run").stat().st_mode) == mode


@pytest.mark.parametrize(
    ("target", "message"),
    [
        (lambda out: out / ".", "holds the sub-folder 'arm_motion', so it is not a previous result"),  # == out
        (lambda out: Path(str(out) + "/"), "holds the sub-folder"),
        (lambda out: out / ".." / "x", "has a '..' component"),
        (lambda out: out / "-x", "starts with '-'"),
        (lambda out: out / ".hidden", "starts with '.'"),
        (lambda out: Path("/"), "expected a plain folder name"),
        (lambda out: out.parent, "holds the sub-folder 'out'"),
    ],
)
def test_run_outputs_refuses_anything_but_a_result_inside_the_output_folder(tmp_path, runs, target, message):
    before = _tree(tmp_path)
    with pytest.raises(ValueError, match=r"^RunOutputs: target ") as e, RunOutputs(target(runs)):
        pytest.fail("the block must not run")
    assert message in str(e.value) and "\n" not in str(e.value)
    assert _tree(tmp_path) == before  # nothing created, nothing removed


def test_run_outputs_refuses_links_files_the_working_folder_and_other_folders(tmp_path, runs, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "precious.txt").write_text("keep")
    (runs / "linked").symlink_to(elsewhere)
    (runs / "file").write_text("not a result")
    before = _tree(tmp_path)
    cases = [
        (runs / "linked", "is a symbolic link"),
        (runs / "file", "exists and is not a folder"),
        (runs / "new", "is not directly inside the output folder"),
    ]
    for target, message in cases:
        folder = elsewhere if target.name == "new" else None
        with pytest.raises(ValueError, match=message), RunOutputs(target, output_folder=folder):
            pytest.fail("the block must not run")
    monkeypatch.chdir(runs / "static_load")
    with pytest.raises(ValueError, match="is the working folder or one of its parents"), RunOutputs(Path.cwd()):
        pytest.fail("the block must not run")
    assert _tree(tmp_path) == before
    with RunOutputs(runs / "new", output_folder=runs) as folder:  # directly inside: fine
        (folder / "a").write_text("a")
    assert (runs / "new" / "a").read_text() == "a"


def test_an_exception_leaves_the_previous_result_and_no_temporary_folder(runs):
    before = _tree(runs)
    with pytest.raises(RuntimeError, match="diverged"), RunOutputs(runs / "static_load") as folder:
        (folder / "summary.json").write_text("half written")
        raise RuntimeError("diverged")
    assert _tree(runs) == before


def test_a_failed_swap_puts_the_previous_result_back(runs, monkeypatch):
    before = _tree(runs)
    real_rename = os.rename
    calls = []

    def rename(src, dst):
        calls.append(Path(dst).name)
        if len(calls) == 2:  # the new result into place
            raise OSError(28, "No space left on device")
        real_rename(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError, match=r"static_load: cannot rename the new result into place \(No space left"):
        with RunOutputs(runs / "static_load") as folder:
            (folder / "summary.json").write_text("new")
    assert calls[1] == "static_load" and _tree(runs) == before


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_no_temporary_folder_is_left_after_sigterm_or_ctrl_c(runs, signum):
    script = textwrap.dedent(
        f"""
        import sys, time
        from flexdrake.station.run_support import RunOutputs
        with RunOutputs({str(runs / "static_load")!r}) as folder:
            (folder / "summary.json").write_text("half written")
            print("ready", flush=True)
            time.sleep(60)
        """
    )
    before = _tree(runs)
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ctrl_c_as_from_a_terminal,  # tests/signals.py
    )
    try:
        assert proc.stdout.readline() == "ready\n"
        assert len(list(runs.iterdir())) == 3  # the temporary folder exists
        proc.send_signal(signum)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # SIGTERM: SystemExit(143); Ctrl-C: an uncaught KeyboardInterrupt, which Python turns back into SIGINT.
    assert proc.returncode == (128 + signal.SIGTERM if signum == signal.SIGTERM else -signal.SIGINT)
    assert _tree(runs) == before
