"""`flexdrake estimate --inertia imu`: the clamp's motion from a log's IMU columns, against the exact rod."""

import csv

import numpy as np
import pytest

from flexdrake.core import paper
from flexdrake.core.cli import ALPHA_TIME_CONSTANT, GYRO_PREFILTER_TIME_CONSTANT, main
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.imu_readout import ImuReadout, imu_sample, lower_half_pwl
from flexdrake.core.rod import RodLoad, solve_rod

TIP = RodLoad(force=np.array([0.0, -8.0, 3.0]), moment=np.array([0.5, 0.0, -1.0]))
A_C0 = np.array([4.0, -6.0, 9.0])  # m/s²
OMEGA0 = np.array([0.5, -1.2, 0.8])  # rad/s at t = 0
ALPHA = np.array([6.0, 15.0, -12.0])  # rad/s², constant: ω(t) = ω0 + α t
TIMES = np.array([0.0, 0.002, 0.004, 0.006])


def _write_log(path, link, *, rows=None):
    """A log whose rows hold the exact rod's strains under TIP and the clamp motion at each t, and an ideal IMU's
    readings of that motion (m = a − g); returns the rod's F_Cno_C0 per row ([torque; force])."""
    g = paper.gravity_C0()
    header = ["t"] + [f"eps_{c}_{i}" for i in range(1, link.num_stations + 1) for c in ("alpha", "y", "z")]
    header += ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"]
    truths, lines = [], []
    for t in TIMES:
        omega = OMEGA0 + ALPHA * t
        sol = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=np.r_[A_C0, omega, ALPHA])
        truths.append(sol.F_Cno_C0)
        lines.append([t, *sol.strains().ravel(), *(A_C0 - g), *omega])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header if rows is None else rows(header))
        w.writerows(lines)
    return np.array(truths)


def _read(path):
    with open(path) as f:
        r = list(csv.DictReader(f))
    force = np.array([[float(row[k]) for k in ("fx_0", "fy_0", "fz_0")] for row in r])
    moment = np.array([[float(row[k]) for k in ("mx_0", "my_0", "mz_0")] for row in r])
    return force, moment, np.array([int(row["valid"]) for row in r])


def test_the_imu_columns_remove_the_inertial_load(link, tmp_path):
    log, out = tmp_path / "log.csv", tmp_path / "out.csv"
    truth = _write_log(log, link)
    argv = ["estimate", LINK, str(log), "-o", str(out)]
    raw = ["--alpha-time-constant", "0", "--gyro-prefilter-time-constant", "0"]  # α the raw difference of ω
    assert main([*argv, "--inertia", "imu", *raw, "--axial-force-prior", "none"]) == 0
    force, moment, valid = _read(out)
    assert valid.all()
    # From the second row on, the raw difference of ω over t is α exactly (ω is linear in t), so the estimate is the
    # core's body-force model on the rod's strains: within 1e-3 of the wrench's size, as tests/core/test_body_forces
    # holds it (measured ≤ 1e-5, the curvature fit), F_x (poorly observed) excluded.
    f_true, m_true = truth[1:, 3:], truth[1:, :3]
    size_f, size_m = np.linalg.norm(f_true, axis=1, keepdims=True), np.linalg.norm(m_true, axis=1, keepdims=True)
    assert np.all(np.abs(force[1:, 1:] - f_true[:, 1:]) <= 1e-3 * size_f)
    assert np.all(np.abs(moment[1:] - m_true) <= 1e-3 * size_m)
    # The first row has no previous ω: α = 0 there, which the rod's α = 15 rad/s² makes visibly wrong.
    assert np.abs(force[0, 1:] - truth[0, 4:]).max() > 0.1


LINK = "models/links/paper_link.yaml"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[2])


def test_a_missing_imu_column_names_file_row_and_column(link, tmp_path, capsys):
    log = tmp_path / "log.csv"
    _write_log(log, link, rows=lambda header: [h if h != "gyro_y" else "gyro_Y" for h in header])
    assert main(["estimate", LINK, str(log), "--inertia", "imu"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"flexdrake: error: {log}: row 1, column 'gyro_y': missing; --inertia imu needs")
    assert "\n" not in err


def test_time_stamps_must_increase_for_the_imu(link, tmp_path, capsys):
    log = tmp_path / "log.csv"
    _write_log(log, link)
    lines = log.read_text().splitlines()
    lines[3] = "0.002" + lines[3][lines[3].index(",") :]  # row 4 repeats row 3's t
    log.write_text("\n".join(lines) + "\n")
    assert main(["estimate", LINK, str(log), "--inertia", "imu"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"flexdrake: error: {log}: row 4, column 't': 0.002 does not increase (row 3: 0.002)")


def test_imu_needs_the_selfweight_model(link, tmp_path, capsys):
    log = tmp_path / "log.csv"
    _write_log(log, link)
    assert main(["estimate", LINK, str(log), "--inertia", "imu", "--selfweight", "none"]) == 2
    assert "option.inertia='imu' needs selfweight='model'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # argparse: "joints" needs the arm's model, not offered here
        main(["estimate", LINK, str(log), "--inertia", "joints"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'joints'" in capsys.readouterr().err


def test_a_missing_gyroscope_reading_invalidates_its_row_and_restarts_alpha(link, tmp_path):
    log, out = tmp_path / "log.csv", tmp_path / "out.csv"
    _write_log(log, link)
    lines = log.read_text().splitlines()
    cells = lines[2].split(",")
    cells[-2] = ""  # file row 3 (the second data row): gyro_y empty
    lines[2] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    raw = ["--alpha-time-constant", "0", "--gyro-prefilter-time-constant", "0"]
    assert main(["estimate", LINK, str(log), "-o", str(out), "--inertia", "imu", *raw]) == 0
    _, _, valid = _read(out)
    np.testing.assert_array_equal(valid, [1, 0, 1, 1])


def test_the_default_filters_are_the_stations_imu_readout(link, tmp_path):
    """With its defaults the CLI turns a log's IMU columns into the clamp's motion as the station's fused sensor
    does (`core.imu_readout`: the gyro pre-filter, then the filtered difference, ideal readings, the motion of the
    row itself): a log sampled at the station's 2 ms with ω = 0 at its first row (where both filters start alike)
    gives the estimate of that motion, row by row."""
    period, rows = 0.002, 12
    g = paper.gravity_C0()
    times = period * np.arange(rows)
    omega = np.outer(np.sin(40.0 * times), [0.5, -1.2, 0.8]) + np.outer(times, ALPHA)  # ω(0) = 0, rad/s
    header = ["t"] + [f"eps_{c}_{i}" for i in range(1, link.num_stations + 1) for c in ("alpha", "y", "z")]
    header += ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"]
    strains = []
    with open(tmp_path / "log.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for k, t in enumerate(times):
            sol = solve_rod(link, TIP, gravity_C0=g, self_weight=True, clamp_motion=np.r_[A_C0, omega[k], ALPHA])
            strains.append(sol.strains())
            w.writerow([t, *sol.strains().ravel(), *(A_C0 - g), *omega[k]])
    out = tmp_path / "out.csv"
    assert main(["estimate", LINK, str(tmp_path / "log.csv"), "-o", str(out), "--inertia", "imu"]) == 0
    force, moment, valid = _read(out)
    assert valid.all()
    readout = ImuReadout(sample_period=period, alpha_filter_time_constant=ALPHA_TIME_CONSTANT,
                         gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT, aligned=True)  # fmt: skip
    state, motion = readout.initial_state(), np.empty((rows, 9))
    knots, slopes = lower_half_pwl()
    for k, t in enumerate(times):
        imu_sample(np.r_[A_C0 - g, omega[k]], g, t, readout.kernel_params(), knots, slopes, state, motion[k])
    estimator = LinkEstimator.from_config(link, EstimatorConfig(selfweight="model", inertia="imu"))
    reference = estimator.estimate(np.array(strains), gravity_C0=g, clamp_motion=motion)
    # The same equations, evaluated in another order (the CLI's per-row gains from Δt, the kernel's constants); the
    # CSV keeps 17 significant digits.
    np.testing.assert_allclose(force, reference.F_Cno_C0[:, 3:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(moment, reference.F_Cno_C0[:, :3], rtol=0, atol=1e-9)
