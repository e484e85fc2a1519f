"""What the fused sensor's one read of the plant state saves (issue 11; information, no target).

The station's fused sensor reads the simulation plant's state in one input and takes the gauges' noise-free strains
K_ε x and the arm's q, v out of it in its compiled call (`FlexibleLinkSensor(plant_state_readout=...)`). Before, it
read two inputs: the gauges' C++ read-out (`StrainGaugeArray(sampled_by_consumer=True).strains_true_now`, a
`MatrixGain` of the plant state in a Diagram) and the arm's state (the plant's per-instance state port, or q split
from it by a `Demultiplexer`). This benchmark builds `bench_sensing`'s fused rows both ways in one process: the
station's wiring, and the same sensor and settings with the two-port wiring (`two_port_wiring`: the station's own
call of `AddFlexibleLinkSensing`, with the plant-state input swapped for those two systems and ports), and times
them interleaved with `bench_sensing.run` (CPU time by default, best per slice over `--repeats`). Reported per row:
µs per 1 ms step of each wiring, the ratio to the plant + controller, and the difference (new − old).

    ./run python -m benchmarks.bench_plant_state_read [--segments 20 5] [--repeats 7] [--duration 2.0]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
from unittest import mock

import numpy as np
from pydrake.systems.primitives import Demultiplexer

from benchmarks import bench_sensing
from benchmarks._common import print_table, write_json
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.strain_gauges import StrainGaugeArray
from flexdrake.station import simulated_sensing
from flexdrake.systems.link_sensor import FlexibleLinkSensor
from flexdrake.systems.sensing import AddFlexibleLinkSensing

ROWS = tuple(c.label for c in bench_sensing.CASES if c.stage == 4 and c.selfweight == "model")
"""`bench_sensing`'s fused rows with the self-weight model: 1 kHz ideal and the main job's settings, each without
and with the IMU."""
PLANT_ROW = "plant + controller"
ARM = "ur5e"  # bench_sensing's arm model instance (`AddUr5e`)


def two_port_wiring(**kwargs):
    """`AddFlexibleLinkSensing` as the station calls it, with its plant-state input replaced by the two-port wiring:
    the gauges' C++ read-out of the plant state and the arm's state port ([q; v] for a sensor that computes the
    clamp's motion, else q through a `Demultiplexer`)."""
    readout = kwargs.pop("plant_state_readout")
    plant_state = kwargs.pop("plant_state_port")
    if readout is None:
        return AddFlexibleLinkSensing(**kwargs)
    builder = kwargs["builder"]
    plant = plant_state.get_system()
    arm = plant.GetModelInstanceByName(ARM)
    gauges = builder.AddSystem(
        StrainGaugeArray(readout.strain_readout, sample_period=kwargs["config"].sample_period, sampled_by_consumer=True)
    )
    builder.Connect(plant_state, gauges.get_input_port(0))
    kwargs["strains_port"] = gauges.GetOutputPort("strains_true_now")
    reads_state = any(kwargs.get(key) is not None for key in ("joint_motion", "arm_acceleration_port", "imu_vdot_step"))
    if reads_state:
        kwargs["arm_state_port"] = plant.get_state_output_port(arm)
    else:
        split = builder.AddSystem(Demultiplexer([plant.num_positions(arm), plant.num_velocities(arm)]))
        builder.Connect(plant.get_state_output_port(arm), split.get_input_port())
        kwargs["arm_position_port"] = split.get_output_port(0)
    return AddFlexibleLinkSensing(**kwargs)


def _build(label: str, link: FlexibleLinkParams, args, num_segments: int, two_ports: bool):
    """`bench_sensing.build` of the row `label`, with the station's wiring or (`two_ports`) the two-port one."""
    case = next(c for c in bench_sensing.CASES if c.label == label)
    wiring = (
        mock.patch.object(simulated_sensing, "AddFlexibleLinkSensing", two_port_wiring)
        if two_ports
        else contextlib.nullcontext()
    )
    with wiring:
        built = bench_sensing.build(case, link, args.duration, num_segments)
    for sensor in (system for system in built.diagram.GetSystems() if isinstance(system, FlexibleLinkSensor)):
        assert sensor.HasInputPort("strains") is two_ports and sensor.HasInputPort("plant_state") is not two_ports
    return built


def measure(num_segments: int, link: FlexibleLinkParams, args) -> list[dict]:
    built = {("plant", PLANT_ROW): _build(PLANT_ROW, link, args, num_segments, False)}
    for label in ROWS:
        built[("plant_state", label)] = _build(label, link, args, num_segments, False)
        built[("two_ports", label)] = _build(label, link, args, num_segments, True)
    timed: dict = {key: [] for key in built}
    for _ in range(args.repeats):
        for key, b in built.items():
            timed[key].append(bench_sensing.run(b, args.duration, args.slice)[args.clock])
    steps = round(args.duration / bench_sensing.TIME_STEP)
    per_step = {key: float(np.min(t, axis=0).sum()) / steps * 1e6 for key, t in timed.items()}
    plant = per_step[("plant", PLANT_ROW)]
    rows, out = [], []
    for label in ROWS:
        new, old = per_step[("plant_state", label)], per_step[("two_ports", label)]
        rows.append([label, old, new, f"{100 * (old - plant) / plant:.1f} %", f"{100 * (new - plant) / plant:.1f} %",
                     f"{new - old:+.2f}"])  # fmt: skip
        out.append({"label": label, "num_segments": num_segments, "two_ports_us_per_step": old,
                    "plant_state_us_per_step": new, "plant_us_per_step": plant,
                    "difference_us_per_step": new - old})  # fmt: skip
    print_table(
        f"The fused sensor's inputs, N={num_segments} (plant + controller {plant:.1f} µs per step; {args.repeats} "
        f"interleaved runs of {args.duration} s, best per {args.slice} s slice, {args.clock} time)",
        ["row", "two ports µs/step", "plant state µs/step", "two ports vs plant", "plant state vs plant",
         "new − old µs/step"],
        rows,
    )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--segments", type=int, nargs="+", default=list(bench_sensing.NUM_SEGMENTS),
                        choices=bench_sensing.NUM_SEGMENTS, help="segment counts (bench_sensing's)")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=7, help="runs per case, interleaved; the best per slice counts")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--slice", type=float, default=0.1, help="simulated seconds per timed slice")
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    args = parser.parse_args()
    link = FlexibleLinkParams.paper_link()
    rows = [row for n in args.segments for row in measure(n, link, args)]
    write_json(
        "plant_state_read",
        {
            "benchmark": "plant_state_read",
            "description": "bench_sensing's fused rows with the sensor reading the plant state (the station's wiring) "
            "and with the two-port wiring (the gauges' read-out and the arm's state), interleaved in one process",
            "drake_version": importlib.metadata.version("drake"),
            "repeats": args.repeats,
            "duration": args.duration,
            "slice": args.slice,
            "clock": args.clock,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
