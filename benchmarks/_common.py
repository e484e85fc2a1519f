"""Helpers shared by the benchmark scripts: timing, result tables and JSON output."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def best_time(fn: Callable[[], object], *, repeat: int = 5, number: int = 1) -> float:
    """Best wall time of `number` calls, over `repeat` runs (s per call)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def slice_times(simulator, duration: float, slice_duration: float) -> dict[str, list[float]]:
    """{"cpu": ..., "wall": ...}: this thread's CPU time (`time.thread_time`) and the wall time (s) of each slice of
    `slice_duration` simulated seconds as `simulator` (initialised, at t = 0) advances to `duration`. The benchmarks
    take each slice's best over interleaved repeats and sum them: the same part of the same motion in every case,
    each slice from its least disturbed run (another tenant of the shared machine only ever adds time)."""
    times: dict[str, list[float]] = {"cpu": [], "wall": []}
    for k in range(1, math.ceil(duration / slice_duration - 1e-9) + 1):
        start, start_cpu = time.perf_counter(), time.thread_time()
        simulator.AdvanceTo(min(k * slice_duration, duration))
        times["cpu"].append(time.thread_time() - start_cpu)
        times["wall"].append(time.perf_counter() - start)
    return times


def print_table(title: str, header: list[str], rows: list[list[object]]) -> None:
    """Prints a fixed-width table."""
    cells = [header] + [[f"{c:.4g}" if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    print(f"\n{title}")
    for k, r in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


def write_json(name: str, payload: dict) -> Path:
    """Writes benchmarks/results/<name>.json with the machine's description."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    machine = {"python": platform.python_version(), "processor": platform.machine()}
    machine["glibc_tunables"] = os.environ.get("GLIBC_TUNABLES")  # `./run` sets the allocator's tcache_count
    payload = {"machine": machine, **payload}
    path.write_text(json.dumps(payload, indent=2))
    print(f"\nwrote {path}")
    return path


def moving_ur5e_with_link(builder, link, duration: float):
    """The benchmarks' moving arm: the shipped UR5e carrying `link` (the station's default mounting and plant
    config), driven from home through a 0.8/−0.3/0.4/0.2/0.5/0.6 rad joint move in `duration` s by Drake's C++
    `InverseDynamicsController` (a PID with a triple pole at 12 rad/s on an arm-only control plant). Returns
    (plant, arm, link_model, control_plant, flange_frame); the plant is finalised, the caller builds the diagram and
    sets the arm at `UR5E_HOME_Q`."""
    import numpy as np
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
    from pydrake.systems.controllers import InverseDynamicsController
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
    from flexdrake.sim.simulated_link import AddFlexibleLink
    from flexdrake.station.scenario import Scenario

    scenario = Scenario()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    arm = AddUr5e(plant)
    flange = plant.GetFrameByName("flange", arm)
    model = AddFlexibleLink(plant, link, flange_frame=flange, X_FC0=scenario.link.X_FC0.GetDeterministicValue())
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    w = 12.0  # rad/s, the PID's triple pole (bench_sensing.py)
    controller = builder.AddSystem(
        InverseDynamicsController(control_plant, np.full(6, 3 * w**2), np.full(6, w**3), np.full(6, 3 * w), False)
    )
    q_end = UR5E_HOME_Q + np.array([0.8, -0.3, 0.4, 0.2, 0.5, 0.6])
    move = PiecewisePolynomial.CubicShapePreserving([0.0, duration], np.column_stack([UR5E_HOME_Q, q_end]), True)
    reference = builder.AddSystem(TrajectorySource(move, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))
    return plant, arm, model, control_plant, flange
