"""The endpoint force at contact on the real scenes (issue 12): static against modal estimators, in the loop.

Scenes: the test bench's contact scenes (`flexdrake/station/suite`): a_slide (the main job: 1 s press ramp, slide),
b_touchdown (5 cm/s position-controlled touchdown, then a 10 N force step), c_ramp_step (issue 12's case: the press
force ramps to 10 N in 0.1 s from 4 mm above the table, so force control drives the probe onto the table; then a
15 N step and back). Each runs closed-loop (the reference hybrid controller on the estimate, 1 µε gauges, the MEMS
IMU of `ImuNoiseConfig.mems()`) with the estimator configurations of `CONFIGS`; the metrics are the bench's
(`flexdrake.station.contact_tasks.contact_metrics`), plus:

- `after_contact_skip20_rms_N`: estimated − true normal force from 20 ms to 0.5 s after first contact (what is left
  once the impact itself, which no estimator sampled at 500 Hz can follow, is over);
- `latency_floor_1ms_N`, `latency_floor_2ms_N`, `latency_floor_4ms_N`: the after-contact RMS of an ideal estimator
  that is exact but 1, 2 or 4 ms late, est(t) = f(t − d), on the same run's true force (logged at 1 ms): the floor
  of the issue's metric for any causal estimator with that latency (one gauge sample is 2 ms at the station's
  500 Hz, 1 ms with `--sample-period 0.001`).

`--sample-period` sets the gauges' and the estimator's period (the station's 0.002 s by default): what faster gauges
buy at the impact. A run at another period writes its JSON under its own name (`contact_estimate_T<ms>ms.json`), so
that the default's results are not replaced.

Targets (issue 12's closing note, contact after a 0.1 s force ramp, c_ramp_step): `after_contact_estimate_rms_N`
≤ 0.3 N, `precontact_phantom_max_N` ≤ 0.5 N; and (the task's brief) the slide's accuracy kept, a_slide
`estimate_vs_true_rms_N` ≤ 0.1 N. Pass/fail is reported for each (and the same two contact targets on a and b).

    ./run python -m benchmarks.bench_contact_estimate [--scenes a_slide,b_touchdown,c_ramp_step]
        [--configs static_none,...] [--seeds 7,8,9] [--sample-period 0.002]

Writes benchmarks/results/contact_estimate.json (`contact_estimate_T1ms.json` at 0.001 s).
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from benchmarks._common import print_table, write_json

SCENES = ("a_slide", "b_touchdown", "c_ramp_step")
BASE = {"order": "second", "selfweight": "model", "sample_period": 0.002, "axial_force_prior": 5.0,
        "strain_noise": 1.0e-6, "inertia_contact_force": None}  # fmt: skip
CONFIGS = {
    "static_none": {"dynamics": "static", "inertia": "none"},  # a link at rest
    "static_imu": {"dynamics": "static", "inertia": "imu", "inertia_contact_force": None},  # compensated always
    "static_imu_gated": {"dynamics": "static", "inertia": "imu", "inertia_contact_force": 2.0},  # the station's
    "modal_v0_none": {"dynamics": "modal", "inertia": "none", "force_random_walk": 100.0,
                      "modal_contact_force": None},  # the observer as first wired into the station
    "modal_none": {"dynamics": "modal", "inertia": "none"},
    "modal_imu": {"dynamics": "modal", "inertia": "imu"},  # the proposal: EstimatorConfig's modal defaults
}  # fmt: skip
TARGETS = {
    "after_contact_estimate_rms_N": 0.3,
    "precontact_phantom_max_N": 0.5,
}
SLIDE_TARGET = ("estimate_vs_true_rms_N", 0.1)
LOG_PERIOD = 1e-3
"""The logs at 1 ms (the bench's 4 ms metrics are computed on every 4th sample: the same instants)."""


def _suite_folder(
    folder: Path, scenes: list[str], configs: list[str], seeds: list[int], sample_period: float
) -> list[str]:
    from flexdrake.station.suite import SUITE_DIR

    names = []
    for scene in scenes:
        raw = yaml.safe_load((SUITE_DIR / f"{scene}.yaml").read_text())
        for config in configs:
            for seed in seeds:
                entry = dict(raw)
                scenario = dict(entry["scenario"])
                scenario["name"] = f"{scene}__{config}__{seed}"
                scenario["random_seed"] = seed
                scenario["estimator"] = {**BASE, **CONFIGS[config], "sample_period": sample_period}
                # The modal observer's separate IMU chain samples Drake's Accelerometer at instants; the fused
                # sensor of the static ones the station's default mean (`ImuNoiseConfig.accelerometer_sampling`).
                sampling = "instant" if CONFIGS[config]["dynamics"] == "modal" else "mean"
                scenario["imu"] = {**scenario.get("imu", {}), "accelerometer_sampling": sampling}
                entry["scenario"] = scenario
                (folder / f"{scenario['name']}.yaml").write_text(yaml.safe_dump(entry, sort_keys=False))
                names.append(scenario["name"])
    return names


def _extra_metrics(log: dict) -> dict:
    """The 1 ms log's extras (module docstring), on the bench's 4 ms instants."""
    t, f = log["t"], log["contact_force_W"][:, 2]
    sel = np.arange(0, len(t), round(4e-3 / LOG_PERIOD))
    ts, fs, est = t[sel], f[sel], log["F_Cno_W_est"][sel, 5]
    contact = (log["in_contact"][sel, 0] > 0.5) & (ts >= 0.3)
    if not contact.any():
        return {}
    first = ts[np.argmax(contact)]
    window = (ts >= first) & (ts < first + 0.5)
    late = window & (ts >= first + 0.02)
    out = {"after_contact_skip20_rms_N": float(np.sqrt(np.mean((est - fs)[late] ** 2)))}
    for ms in (1, 2, 4):
        delayed = np.interp(ts - 1e-3 * ms, t, f)
        out[f"latency_floor_{ms}ms_N"] = float(np.sqrt(np.mean((delayed - fs)[window] ** 2)))
    return out


def run(scenes: list[str], configs: list[str], seeds: list[int], sample_period: float) -> list[dict]:
    """Each scene × config × seed in this process (`flexdrake.station.suite.run_entry`, the suite's own runner, with
    the logs at 1 ms), one after the other."""
    import flexdrake.station.hybrid_force_run as hybrid_force_run
    from flexdrake.station.suite import SuiteEntry, run_entry

    hybrid_force_run.LOG_PERIOD = LOG_PERIOD
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-contact-") as tmp:
        folder = Path(tmp)
        for name in _suite_folder(folder, scenes, configs, seeds, sample_period):
            scene, config, seed = name.split("__")
            entry = SuiteEntry.load(folder / f"{name}.yaml")
            result = run_entry(entry.name, entry.scenario_yaml, "flexdrake", None, False, [])
            if result["status"] != "ok":
                raise RuntimeError(f"{name}: {result['error']}\n{result['traceback']}")
            log = dict(np.load(io.BytesIO(result["files"]["log_flexdrake.npz"])))
            metrics = _bench_metrics(entry, log)
            metrics.update(_extra_metrics(log))
            metrics["wall_time_s"] = result["wall_time_s"]
            rows.append({"scene": scene, "config": config, "seed": int(seed), **metrics})
            print(
                f"{name}: after {metrics['after_contact_estimate_rms_N']:.3f} N RMS, phantom "
                f"{metrics['precontact_phantom_max_N']:.3f} N ({result['wall_time_s']:.1f} s)",
                flush=True,
            )
    return rows


def _bench_metrics(entry, log: dict) -> dict:
    """`contact_metrics` on the 1 ms log's 4 ms instants (the suite's own log period: the same samples)."""
    from flexdrake.station.contact_tasks import contact_metrics
    from flexdrake.station.scenario import load_scenario

    scenario = load_scenario(data=entry.scenario_yaml)
    sel = np.arange(0, len(log["t"]), round(4e-3 / LOG_PERIOD))
    return contact_metrics(scenario, {k: v[sel] for k, v in log.items()})


def verdicts(rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        v = {f"{k} <= {limit}": (r.get(k) is not None and r[k] <= limit) for k, limit in TARGETS.items()}
        if r["scene"] == "a_slide":
            key, limit = SLIDE_TARGET
            v[f"{key} <= {limit}"] = r.get(key) is not None and r[key] <= limit
        out.append({"scene": r["scene"], "config": r["config"], "seed": r["seed"], "pass": v})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--seeds", default="7", help="random seeds (gauges, IMU), comma-separated")
    parser.add_argument(
        "--sample-period", type=float, default=BASE["sample_period"], help="the gauges' and estimator's period (s)"
    )
    args = parser.parse_args()
    period = args.sample_period
    from flexdrake.station.scenario import Scenario

    step = Scenario().plant_config.time_step  # the scenes' plant step (the scenario checks the same at load)
    if not (period > 0 and abs(period / step - round(period / step)) < 1e-9):
        parser.error(f"--sample-period={period!r}; expected a positive multiple of the plant's {step!r} s step")
    scenes, configs = args.scenes.split(","), args.configs.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    started = time.perf_counter()
    rows = run(scenes, configs, seeds, period)
    keys = ["after_contact_estimate_rms_N", "after_contact_estimate_max_N", "after_contact_skip20_rms_N",
            "precontact_phantom_max_N", "estimate_vs_true_rms_N", "force_rms_error_N", "latency_floor_1ms_N",
            "latency_floor_2ms_N", "latency_floor_4ms_N"]  # fmt: skip
    short = ["after RMS", "after max", "after 20ms+", "phantom max", "steady est", "force err", "floor 1ms",
             "floor 2ms", "floor 4ms"]  # fmt: skip
    checks = verdicts(rows)
    table = []
    for r, v in zip(rows, checks, strict=True):
        mark = " ".join(("pass" if ok else "FAIL") for ok in v["pass"].values())
        table.append([r["scene"], r["config"], r["seed"], *[r.get(k, float("nan")) for k in keys], mark])
    print_table(
        f"Contact estimate, closed loop, gauges at {1e3 * period:g} ms "
        "(N; targets: after RMS <= 0.3, phantom <= 0.5, a_slide steady <= 0.1)",
        ["scene", "config", "seed", *short, "targets"],
        table,
    )
    default = abs(period - BASE["sample_period"]) < 1e-12
    write_json(
        "contact_estimate" if default else f"contact_estimate_T{1e3 * period:g}ms",
        {
            "sample_period": period,
            "configs": {k: {**BASE, **CONFIGS[k], "sample_period": period} for k in configs},
            "targets": {**TARGETS, "a_slide " + SLIDE_TARGET[0]: SLIDE_TARGET[1]},
            "rows": rows,
            "verdicts": checks,
            "wall_time_s": time.perf_counter() - started,
        },
    )


if __name__ == "__main__":
    main()
