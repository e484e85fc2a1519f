"""flexdrake as a user installs it: built into a wheel, installed (not editable) outside the checkout, then used.

The wheel is built offline (`--no-build-isolation --no-index`, with the environment's own setuptools, which the
`test`/`dev` extras keep at the build backend's minimum) from a clean copy of the sources, so that neither the
checkout's `build/` folder (setuptools never empties it: a deleted module would still ship) nor a concurrent run can
leak into it. It is installed with `pip install --target` into a temporary folder, reusing this environment's
Drake, NumPy and SciPy, and a fresh interpreter run from a folder outside the checkout, with only that folder on
PYTHONPATH, builds and steps the default station.

The environment running the tests has flexdrake installed editable. Setuptools' editable finder is *appended* to
`sys.meta_path`, after the path finder, so the PYTHONPATH copy wins for `flexdrake` itself; but the finder stays
there as a fallback, and a direct subpackage missing from the installed copy (`flexdrake.station`, say) would be
imported silently from the checkout. Hence the wheel's file list is checked against the checkout, and the child
checks that every flexdrake module it imported came from the installed copy.
"""

from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SETUPTOOLS_MINIMUM = (77,)  # pyproject's [build-system] requires

# Run in the child interpreter: argv = [site folder, checkout].
CHILD = textwrap.dedent(
    """
    import contextlib
    import io
    import sys
    from pathlib import Path

    import numpy as np

    site, checkout = (Path(a).resolve() for a in sys.argv[1:3])

    def inside(path, folder):
        return folder in Path(path).resolve().parents

    import flexdrake

    assert inside(flexdrake.__file__, site), f"flexdrake imported from {flexdrake.__file__}, not from {site}"

    from flexdrake.core.resources import PAPER_LINK_FILE, models_dir, resolve_path, shipped_file

    assert models_dir() == site / "flexdrake" / "models", models_dir()
    assert inside(shipped_file(PAPER_LINK_FILE), site)
    assert inside(resolve_path("package://flexdrake/ur5e/ur5e.urdf"), site)

    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import Simulator

    from flexdrake.sim.models import UR5E_URL, make_parser

    plant = MultibodyPlant(0.0)  # kept in a variable: a Parser does not keep its plant alive
    parser = make_parser(plant)
    assert Path(parser.package_map().GetPath("flexdrake")).resolve() == models_dir()
    parser.AddModels(url=UR5E_URL)

    from flexdrake.core.params import FlexibleLinkParams

    link = FlexibleLinkParams.paper_link()
    assert link.num_stations > 0

    from flexdrake.station.flexible_arm_station import MakeFlexibleArmStation
    from flexdrake.station.scenario import Scenario

    station = MakeFlexibleArmStation(Scenario())
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    actuation = station.GetInputPort("ur5e.actuation")
    actuation.FixValue(context, np.zeros(actuation.size()))
    simulator.AdvanceTo(0.01)
    assert context.get_time() >= 0.01

    state = [context.get_continuous_state_vector().CopyToVector()]
    discrete = context.get_discrete_state()
    state += [discrete.get_vector(i).CopyToVector() for i in range(discrete.num_groups())]
    state = np.concatenate(state)
    assert state.size > 0 and np.all(np.isfinite(state)), "non-finite station state"

    def as_array(value, name):
        if hasattr(value, "GetAsMatrix4"):  # RigidTransform
            return value.GetAsMatrix4()
        if hasattr(value, "get_coeffs"):  # SpatialForce, SpatialVelocity, ...
            return value.get_coeffs()
        if isinstance(value, (list, tuple)):  # e.g. the shape: a list of poses
            return np.concatenate([as_array(v, name).ravel() for v in value]) if value else np.zeros(0)
        if isinstance(value, (bool, int, float, np.ndarray)):
            return np.asarray(value, dtype=float)
        raise TypeError(f"{name}: no finiteness check for a {type(value).__name__}")

    checked = []
    for i in range(station.num_output_ports()):
        port = station.get_output_port(i)
        if port.get_name().startswith("flexdrake."):
            value = as_array(port.Eval(context), port.get_name())
            assert np.all(np.isfinite(value)), f"{port.get_name()} is not finite: {value}"
            checked.append(port.get_name())
    assert "flexdrake.X_WCn" in checked and "flexdrake.F_Cno_W" in checked, checked

    from flexdrake.core.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["demo"])
    assert rc == 0, out.getvalue()
    assert "paper" in out.getvalue(), out.getvalue()

    from flexdrake.station.suite import SUITE_DIR, load_suite

    assert inside(str(SUITE_DIR), site), SUITE_DIR
    assert len(load_suite()) >= 9  # the test bench's scenario files ship with the package

    from_checkout = sorted(
        name
        for name, module in sys.modules.items()
        if name.partition(".")[0] == "flexdrake"
        and getattr(module, "__file__", None)
        and not inside(module.__file__, site)
    )
    assert not from_checkout, f"imported from outside {site}: {from_checkout}"
    print("OK", len(checked), "flexdrake outputs finite")
    """
)


def _copy_sources(dest: Path) -> Path:
    """The files the wheel is built from: pyproject, README (the long description), the package and `models/`."""
    dest.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("flexdrake", "models"):
        shutil.copytree(REPO / name, dest / name, ignore=ignore)
    for path in [REPO / "pyproject.toml", REPO / "README.md", *REPO.glob("LICEN[CS]E*")]:
        shutil.copy2(path, dest / path.name)
    return dest


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(args, capture_output=True, text=True, check=False, **kwargs)
    assert result.returncode == 0, f"{' '.join(args)} failed:\n{result.stdout}\n{result.stderr}"
    return result


def _package_files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


def test_the_wheel_installs_and_runs_the_default_station_outside_the_checkout(tmp_path):
    setuptools_version = importlib.metadata.version("setuptools")
    if tuple(int(part) for part in setuptools_version.split(".")[:1]) < SETUPTOOLS_MINIMUM:
        pytest.fail(
            f"setuptools {setuptools_version} cannot build flexdrake offline (needs >= 77): "
            'run `python -m pip install -e ".[test]"` (./run does this when pyproject.toml changes)'
        )

    # Build, offline: the environment's setuptools, no index.
    src = _copy_sources(tmp_path / "src")
    dist = tmp_path / "dist"
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(dist), "."],
        cwd=src,
    )
    assert "would be ignored" not in build.stdout + build.stderr, build.stderr
    (wheel,) = dist.glob("flexdrake-*.whl")

    # The wheel holds every module of the package and every file of models/ (as flexdrake/models/), nothing else.
    with zipfile.ZipFile(wheel) as archive:
        names = {n for n in archive.namelist() if not n.split("/")[0].endswith(".dist-info")}
    modules = {f"flexdrake/{p}" for p in _package_files(REPO / "flexdrake") if p.endswith(".py")}
    models = {f"flexdrake/models/{p}" for p in _package_files(REPO / "models")}
    suite = {f"flexdrake/station/suite/{p.name}" for p in (REPO / "flexdrake" / "station" / "suite").glob("*.yaml")}
    assert suite <= names, f"suite files missing from the wheel: {sorted(suite - names)}"
    assert modules <= names, f"missing from the wheel (add the package to pyproject's list): {sorted(modules - names)}"
    modules |= suite  # the test bench's scenario files ship as package data
    assert models <= names, f"model files missing from the wheel: {sorted(models - names)}"
    assert names - modules - models == set(), f"unexpected files in the wheel: {sorted(names - modules - models)}"
    assert "flexdrake/models/package.xml" in names
    assert not any(n.startswith("flexdrake/models/") and n.endswith(".py") for n in names)

    # Install (not editable) into a folder of its own; the dependencies come from this environment.
    site = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)])

    # Use it from a folder outside the checkout, with only the installed copy on PYTHONPATH.
    work = tmp_path / "elsewhere"
    work.mkdir()
    assert REPO not in work.resolve().parents
    script = work / "check_installed_flexdrake.py"
    script.write_text(CHILD)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(PYTHONPATH=str(site), PYTHONNOUSERSITE="1", DRAKE_ALLOW_NETWORK="none", MPLBACKEND="Agg")
    result = _run([sys.executable, str(script), str(site), str(REPO)], cwd=work, env=env, timeout=600)
    assert result.stdout.strip().splitlines()[-1].startswith("OK"), result.stdout
