"""Cost of the task schedule's outputs in a simulation: the previous Python source, today's C++ trajectory, and a
held alternative, read as the main job reads them.

The schedule is the main job's (`hybrid_force_run.DEFAULT_SCENARIO` with its contact schedule: approach,
touch-down, press, slide, release, lift). Its readers, as in the main job: the controller at the 2 ms control
period (emulated by C++ `ZeroOrderHold`s of every port the controller reads: `X_WT_desired` as an abstract
RigidTransform, `V_WT_desired`, `F_desired_T`, `force_selection`), and the loggers at 4 ms (`phase`,
`F_desired_T`, and the pose as a vector). No plant: the schedule's cost alone, per simulated second, over the
schedule's whole duration (interleaved, `--repeats`, best of each).

- `before`: the previous `TaskScheduleSource`, a Python LeafSystem whose five outputs are computed on demand (one
  Python cache entry per time evaluating `TaskSchedule.evaluate` + `orientation`, then a Python calc per port),
  reproduced below; its pose logged through a Python RigidTransform → vector converter;
- `after`: today's `TaskScheduleSource` (a C++ `TrajectorySource` of the exact piecewise polynomial and a
  `Demultiplexer` for the vector ports; a Python leaf for the RigidTransform, once per time read), its pose logged
  from `X_WT_desired_vector`;
- `held`: the alternative considered, a Python LeafSystem with one periodic update at the control period that
  evaluates the schedule for the *next* control instant into state (so that a reader at t_k sees t_k's values),
  every port a C++ state output port.

    ./run python -m benchmarks.bench_task_schedule [--repeats 5]

Writes benchmarks/results/task_schedule.json.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem, State, ValueProducer
from pydrake.systems.primitives import LogVectorOutput, ZeroOrderHold

from benchmarks._common import print_table, write_json
from flexdrake.control.task_schedule import TaskSchedule, TaskScheduleSource
from flexdrake.station import hybrid_force_run
from flexdrake.station.scenario import load_scenario

CONTROL_PERIOD, LOG_PERIOD = 2e-3, 4e-3
VARIANTS = ("before", "after", "held")


class _PythonTaskScheduleSource(LeafSystem):
    """The previous TaskScheduleSource: every output computed on demand in Python from the context's time."""

    def __init__(self, schedule: TaskSchedule) -> None:
        super().__init__()
        self._schedule = schedule
        self._cache = self.DeclareCacheEntry(
            "setpoints",
            ValueProducer(
                allocate=lambda: AbstractValue.Make((np.zeros(3), np.zeros(3), np.zeros(6), np.zeros(6), None, None)),
                calc=lambda c, value: value.set_value(
                    schedule.evaluate(c.get_time()) + schedule.orientation(c.get_time())
                ),
            ),
            prerequisites_of_calc={self.time_ticket()},
        )
        t = {self._cache.ticket()}
        e = self._cache.Eval
        self.DeclareAbstractOutputPort(
            "X_WT_desired",
            lambda: Value(RigidTransform()),
            lambda c, out: out.set_value(RigidTransform(e(c)[4], e(c)[0])),
            prerequisites_of_calc=t,
        )
        self.DeclareVectorOutputPort(
            "V_WT_desired", 6, lambda c, o: o.SetFromVector(np.concatenate([e(c)[5], e(c)[1]])), prerequisites_of_calc=t
        )
        self.DeclareVectorOutputPort("F_desired_T", 6, lambda c, o: o.SetFromVector(e(c)[2]), prerequisites_of_calc=t)
        self.DeclareVectorOutputPort(
            "force_selection", 6, lambda c, o: o.SetFromVector(e(c)[3]), prerequisites_of_calc=t
        )
        self.DeclareVectorOutputPort(
            "phase",
            BasicVector(1),
            lambda c, o: o.SetAtIndex(0, schedule.phase_at(c.get_time())),
            prerequisites_of_calc={self.time_ticket()},
        )


class _HeldTaskSchedule(LeafSystem):
    """One periodic update at the control period storing the next control instant's setpoints; C++ state outputs."""

    def __init__(self, schedule: TaskSchedule, period: float) -> None:
        super().__init__()
        self._schedule, self._period = schedule, period
        self._X = self.DeclareAbstractState(Value(RigidTransform()))
        groups = {name: self.DeclareDiscreteState(n) for name, n in
                  (("V_WT_desired", 6), ("F_desired_T", 6), ("force_selection", 6), ("phase", 1),
                   ("X_WT_desired_vector", 12))}  # fmt: skip
        self._groups = groups
        self.DeclareStateOutputPort("X_WT_desired", self._X)
        for name, index in groups.items():
            self.DeclareStateOutputPort(name, index)
        self.DeclareInitializationUnrestrictedUpdateEvent(lambda c, s: self._store(s, c.get_time()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, lambda c, s: self._store(s, c.get_time() + period))

    def _store(self, state: State, t: float) -> None:
        p, v, wrench, axes = self._schedule.evaluate(t)
        R, w = self._schedule.orientation(t)
        state.get_mutable_abstract_state(int(self._X)).set_value(RigidTransform(R, p))
        values = {
            "V_WT_desired": np.concatenate([w, v]),
            "F_desired_T": wrench,
            "force_selection": axes,
            "phase": [self._schedule.phase_at(t)],
            "X_WT_desired_vector": np.concatenate([p, R.matrix().ravel()]),
        }
        for name, index in self._groups.items():
            state.get_mutable_discrete_state(index).SetFromVector(values[name])


class _PoseToVector(LeafSystem):
    """RigidTransform → [p; R row-major], as the main job's logs convert the previous source's pose."""

    def __init__(self) -> None:
        super().__init__()
        port = self.DeclareAbstractInputPort("X", Value(RigidTransform()))

        def calc(context: Context, out: BasicVector) -> None:
            X = port.Eval(context)
            out.SetFromVector(np.concatenate([X.translation(), X.rotation().matrix().ravel()]))

        self.DeclareVectorOutputPort("vector", 12, calc)


def main_job_schedule() -> TaskSchedule:
    scenario = load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO)
    return hybrid_force_run.with_contact_schedule(scenario).schedule


def build(variant: str, schedule: TaskSchedule):
    builder = DiagramBuilder()
    if variant == "before":
        source = builder.AddSystem(_PythonTaskScheduleSource(schedule))
    elif variant == "after":
        source = builder.AddSystem(TaskScheduleSource(schedule))
    else:
        source = builder.AddSystem(_HeldTaskSchedule(schedule, CONTROL_PERIOD))
    hold = builder.AddSystem(ZeroOrderHold(CONTROL_PERIOD, AbstractValue.Make(RigidTransform())))
    builder.Connect(source.GetOutputPort("X_WT_desired"), hold.get_input_port())
    for name in ("V_WT_desired", "F_desired_T", "force_selection"):
        hold = builder.AddSystem(ZeroOrderHold(CONTROL_PERIOD, 6))
        builder.Connect(source.GetOutputPort(name), hold.get_input_port())
    for name in ("phase", "F_desired_T"):
        LogVectorOutput(source.GetOutputPort(name), builder, LOG_PERIOD)
    if variant == "before":
        converter = builder.AddSystem(_PoseToVector())
        builder.Connect(source.GetOutputPort("X_WT_desired"), converter.get_input_port())
        LogVectorOutput(converter.get_output_port(), builder, LOG_PERIOD)
    else:
        LogVectorOutput(source.GetOutputPort("X_WT_desired_vector"), builder, LOG_PERIOD)
    return builder.Build()


def run(diagram, duration: float) -> float:
    simulator = Simulator(diagram)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved runs per variant; the best counts")
    args = parser.parse_args()
    schedule = main_job_schedule()
    duration = schedule.duration
    diagrams = {v: build(v, schedule) for v in VARIANTS}
    best = dict.fromkeys(VARIANTS, float("inf"))
    for _ in range(args.repeats):
        for v in VARIANTS:
            best[v] = min(best[v], run(diagrams[v], duration))
    ms = {v: 1e3 * best[v] / duration for v in VARIANTS}
    print_table(
        f"task schedule, main job's ({len(schedule.phases)} phases, {duration:.2f} s): controller reads at 2 ms, "
        f"loggers at 4 ms; best of {args.repeats}",
        ["variant", "ms / simulated s", "× before", "µs per control period"],
        [[v, f"{ms[v]:.2f}", f"{ms[v] / ms['before']:.2f}", f"{1e3 * ms[v] * CONTROL_PERIOD:.1f}"] for v in VARIANTS],
    )
    write_json(
        "task_schedule",
        {"duration_s": duration, "repeats": args.repeats, **{f"{v}_ms_per_simulated_s": ms[v] for v in VARIANTS}},
    )


if __name__ == "__main__":
    main()
