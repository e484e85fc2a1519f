"""`flexdrake sweep`: the sweep file's checks, the grid's expansion, a failed run, and a 4-run sweep on a local
Ray with 2 workers (results.csv, sweep.json, plots)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from flexdrake.station import cli
from flexdrake.station.scenario import load_scenario
from flexdrake.station.suite import load_suite_scenario
from flexdrake.station.sweep import (
    Sweep,
    SweepError,
    expand,
    flatten,
    local_ray_head,
    ray_init_arguments,
    run_one,
    run_tasks_on_ray,
)

SWEEP = """\
simulation: hybrid_force
duration: 0.3
seeds: [1, 2]
grid:
  gauges.white_noise_stddev: [[1.0e-6], [5.0e-6]]
baseline: false
plot_metrics: [flexdrake.estimate_valid_fraction]
"""


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({}, "simulation: missing"),
        ({"simulation": "suite"}, "simulation: 'suite' is not one of"),
        ({"simulation": "hybrid_force", "sedes": [1]}, "sedes: unknown key"),
        ({"simulation": "hybrid_force", "seeds": []}, "seeds: []"),
        ({"simulation": "hybrid_force", "duration": -1}, "duration: -1"),
        ({"simulation": "hybrid_force", "grid": {"gauges.white_noise_stddev": 3}}, "grid.gauges.white_noise_stddev"),
        ({"simulation": "arm_motion", "baseline": False}, "baseline: only for hybrid_force"),
        ({"simulation": "b_touchdown", "scenario": "mine.yaml"}, "b_touchdown' is a suite scenario, its own base"),
        ({"simulation": "hybrid_force", "random": {"extra.force_setpoint": {"uniform": [2, 1]}}}, "lo < hi"),
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_key(raw, message):
    with pytest.raises(SweepError) as e:
        Sweep.from_dict(raw, where="t.yaml")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_the_grid_times_the_seeds_and_draws_are_the_runs():
    sweep = Sweep.from_dict(
        {
            "simulation": "static_load",
            "duration": 0.2,
            "seeds": [3, 4, 5],
            "grid": {"gauges.white_noise_stddev": [[1e-6], [2e-6]]},
            "random": {"extra.settle_time": {"uniform": [0.5, 1.0]}},
            "draws": 2,
        }
    )
    runs = expand(sweep)
    assert len(runs) == 2 * 2 * 3
    assert [r.seed for r in runs[:3]] == [3, 4, 5]
    assert all(0.5 <= r.params["extra.settle_time"] <= 1.0 for r in runs)
    assert "random_seed: 4" in runs[1].scenario_yaml


def test_a_misspelt_scenario_key_fails_before_any_run():
    sweep = Sweep.from_dict({"simulation": "hybrid_force", "grid": {"gauges.white_noise_stdev": [[1e-6]]}})
    with pytest.raises(SweepError, match=r"white_noise_stdev"):
        expand(sweep)
    sweep = Sweep.from_dict({"simulation": "hybrid_force", "grid": {"extra.forse_setpoint": [1.0]}})
    with pytest.raises(SweepError, match=r"extra\.forse_setpoint"):
        expand(sweep)


def test_a_suite_scenario_is_swept_over_its_own_scenario_and_its_task_reschedules_each_run():
    sweep = Sweep.from_dict({"simulation": "b_touchdown", "grid": {"extra.touchdown_speed": [0.05, 0.1]}})
    assert sweep.baseline is False  # flexdrake's run alone unless asked
    slow, fast = (load_scenario(data=run.scenario_yaml) for run in expand(sweep))
    suite_scenario = load_scenario(data=load_suite_scenario("b_touchdown").scenario_yaml)
    assert slow.estimator == suite_scenario.estimator and slow.controller == suite_scenario.controller
    assert list(slow.table.X_WT.translation) == list(suite_scenario.table.X_WT.translation)  # its own table
    touchdown = {
        s.name: s.schedule.phases[[p.name for p in s.schedule.phases].index("touchdown")] for s in (slow, fast)
    }
    # the task fills the schedule after the sweep's keys: the same descent (touchdown_height) at twice the speed
    # takes half the time
    assert touchdown["run0001"].duration == pytest.approx(touchdown["run0000"].duration / 2, rel=1e-12)
    with pytest.raises(SweepError, match=r"extra\.touchdown_sped: b_touchdown reads no such extra key"):
        expand(Sweep.from_dict({"simulation": "b_touchdown", "grid": {"extra.touchdown_sped": [0.1]}}))


def test_a_suite_scenario_run_is_scored_against_its_thresholds():
    sweep = Sweep.from_dict({"simulation": "b_touchdown", "duration": 2.8})  # the impact (2.4 s) and 0.4 s after
    (spec,) = expand(sweep)
    result = run_one(sweep.simulation, spec.scenario_yaml, record=False, baseline=False)
    assert result["status"] == "ok", result.get("error")
    flat = flatten(result["summary"])
    assert set(result["summary"]["runs"]) == {"flexdrake"}
    assert flat["duration_s"] == 2.8
    assert flat["flexdrake.bounces"] == 0 and 9.0 < flat["flexdrake.impact_peak_N"] < 15.0  # 10 N command
    # cut 0.4 s after the impact, the run has not pressed long enough for the force metrics: failed, by name
    assert flat["flexdrake.pass"] is False
    assert "force_rms_error_N" in result["summary"]["runs"]["flexdrake"]["failed"]


@pytest.mark.slow
def test_a_sweep_starts_its_own_ray_beside_a_running_one_and_joins_it_by_address():
    # A bare ray.init() joins the Ray that `ray start` left running and then refuses num_cpus (a ValueError before
    # any run): without --address a sweep starts a Ray of its own; with the address it joins that one. The job is
    # a run that fails at once (no simulation): the engine's round trip alone.
    jobs = [("hybrid_force", "link: {probe_radius: null}\n", False, False)]
    with local_ray_head(num_cpus=1) as address:
        for where in (None, address):
            results, info = run_tasks_on_ray(run_one, jobs, workers=1, address=where, quiet=True)
            assert info["address"] == (where or "local")
            assert results[0]["status"] == "failed" and "probe_radius" in results[0]["error"], results


def test_a_joined_ray_is_passed_the_allocator_setting_a_local_one_is_not(monkeypatch):
    # glibc reads GLIBC_TUNABLES when a process starts: a local Ray's workers are started from this process's
    # environment (nothing to pass), a cluster's by its nodes, so joining by address passes it in the job's runtime
    # environment. (That a worker then sees it was checked by hand with `local_ray_head`; a Ray start per test is
    # not worth it.)
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.tcache_count=127")
    local = ray_init_arguments(None, 3)
    assert local["address"] == "local" and local["num_cpus"] == 3 and "runtime_env" not in local
    joined = ray_init_arguments("127.0.0.1:6379", 3)
    assert joined["address"] == "127.0.0.1:6379" and "num_cpus" not in joined  # a running Ray refuses num_cpus
    assert joined["runtime_env"] == {"env_vars": {"GLIBC_TUNABLES": "glibc.malloc.tcache_count=127"}}
    monkeypatch.delenv("GLIBC_TUNABLES")
    assert "runtime_env" not in ray_init_arguments("auto", 1)  # nothing to pass: the cluster's own environment


def test_a_failed_run_is_a_result():
    result = run_one("hybrid_force", "link: {probe_radius: null}\n", record=False, baseline=False)
    assert result["status"] == "failed" and "probe_radius" in result["error"]


def test_flatten_drops_the_runs_level():
    flat = flatten({"runs": {"flexdrake": {"a": 1.0, "b": [1, 2]}}, "scenario": "x", "duration_s": 2.0})
    assert flat == {"duration_s": 2.0, "flexdrake.a": 1.0, "flexdrake.b.0": 1, "flexdrake.b.1": 2}


@pytest.mark.slow
def test_a_four_run_sweep_on_two_local_ray_workers(tmp_path: Path, capsys):
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(SWEEP)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(sweep_file), "-o", str(out), "--workers", "2"]) == 0
    assert "4 runs (0 failed)" in capsys.readouterr().out
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert [r["seed"] for r in rows] == ["1", "2", "1", "2"]
    assert {r["gauges.white_noise_stddev"] for r in rows} == {"[1e-06]", "[5e-06]"}
    assert all(r["status"] == "ok" for r in rows)
    assert "flexdrake.slide_estimated_vs_true_force_rms_N" in rows[0]
    record = json.loads((out / "sweep.json").read_text())
    assert record["engine"] == "ray" and record["workers"] == 2 and record["engine_version"]
    assert [r["status"] for r in record["runs"]] == ["ok"] * 4
    assert record["sweep"]["simulation"] == "hybrid_force"
    assert (out / "plots" / "flexdrake.estimate_valid_fraction__vs__gauges.white_noise_stddev.png").is_file()


def test_estimate_and_demo_are_the_cores(capsys):
    assert cli.main(["--help"]) == 0
    assert "sweep" in capsys.readouterr().out
