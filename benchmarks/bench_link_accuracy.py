"""Accuracy of the lumped flexible link against the exact rod and beam theory (issue 11, "A link that needs fewer
segments"): the table that picks `AddFlexibleLink`'s default joint placement and segment count.

For the joint placements "midpoint" and "gauss" (`flexdrake.sim.simulated_link.joint_layout`) and N nodes, the
link clamped to the world ({C0} = {W}) and brought to its static equilibrium by `SolveLinkStaticEquilibrium` (the
exact equilibrium of the lumped plant, large rotations included), against `flexdrake.core.rod.solve_rod`:

- combined: a 3-D tip force (3, 12, −9) N and moment (1.5, 0.5, −0.8) N·m (torsion included); 25 mm, 1.8 % of L.
- self-weight: the link's own weight, gravity 9.81 m/s² along (0.2, −0.6, −0.77) in {C0} (axial part included).
- paper: the paper's heavier dead weight (2.273 kg on its extension bar, `flexdrake.core.paper`) with self-weight,
  gravity −y of {C0}: 44 mm of deflection with torsion, the static-load sims' case.
- large: a tip force of 168 N along (0, 0.6, −0.8) and 3 N·m of torsion: a deflection of 20 % of L. Reported, not a
  target: its root strain (4.4 mε) is past the yield strain of the aluminium tube (~3.9 mε), so no real load on
  this link bends it so far; it shows how the lumping error grows with the rotations.
- twist: a pure tip torque of 1 N·m (3.5 mrad of twist).

Errors: tip position |p − p_rod| over the deflection |p_rod − L e_x|; tip rotation |log(R_rodᵀ R)| over
|log(R_rod)|; gauge strains max |ε − ε_rod| over max |ε_rod| (all stations and channels, ideal gauges through
`FlexibleLinkModel.station_strains`, i.e. the `strain_readout` matrix). Frequencies: the first three bending
frequencies of the lumped link about its straight shape, exact for the lumped model (the generalized eigenvalues
of the joint stiffness and the mass matrix from `CalcMassMatrix`, over the bend-z joints, which the straight,
axisymmetric chain decouples from the others; no gravity, so no geometric stiffness), against the clamped-free
Euler–Bernoulli beam, β_k L = 1.8751, 4.6941, 7.8548, and (reported) with the tip pinned transversely, as in
contact with the table, against the clamped-pinned beam, β_k L = 3.9266, 7.0686, 10.2102. The plant's tube segments
have rotary inertia, which the Euler–Bernoulli beam has not: the lumped frequencies converge to −0.009 / −0.060 /
−0.14 % (clamped-free; the "N→∞" row, Gauss N = 64), not to 0.

Targets (issue 11: no worse than today's N = 20 midpoint link): on the combined, self-weight and paper loads, tip
position ≤ 0.2 % of the deflection, rotation ≤ 0.5 %, gauge strains ≤ 0.2 %; twist rotation ≤ 0.5 % and strains
≤ 0.2 %; f₁ ≤ 0.1 %. Added here (not in the issue): f₂ and f₃ within 5 %. The first three bending modes are the
ones under 250 Hz, the Nyquist frequency of the sims' 500 Hz control and gauge sampling, so the controller and the
estimator see them; a model that misplaces one by more than a few per cent (N = 3: f₂ −8 %, f₃ +96 %; N = 4:
f₃ −17 %) is a different link for them; it does not decide the default (N = 3 and 4 also miss the paper-load
strains). The default is the smallest N (Gauss preferred on a tie) that meets every target: Gauss N = 5, which the
script checks against `AddFlexibleLink`'s defaults. Also reported: how the gauges see each free mode (the mode's
curvature at the stations through the read-out against the beam's mode shape, after the best scale). The speed
target (≥ 50 % of the rigid arm) is `benchmarks/bench_simulated_link.py`'s.

    ./run python -m benchmarks.bench_link_accuracy [--segments 3 4 5 6 8 10 20] [--output ...json]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import importlib.metadata
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import scipy.linalg
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from benchmarks._common import print_table
from flexdrake.core import paper
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.rod import RodLoad, RodSolution, solve_rod
from flexdrake.sim.simulated_link import (
    DEFAULT_JOINT_PLACEMENT,
    DEFAULT_NUM_SEGMENTS,
    JOINT_PLACEMENTS,
    AddFlexibleLink,
    AddPaperLoadFixture,
    FlexibleLinkModel,
    SolveLinkStaticEquilibrium,
)

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "link_accuracy.json"
SEGMENTS = (3, 4, 5, 6, 8, 10, 20)
REFERENCE_SEGMENTS = 64  # the converged lumped model (Gauss), for the rotary-inertia floor of the frequencies
CLAMPED_FREE_BETA_L = np.array([1.8751040687119611, 4.694091132974175, 7.854757438237613])
CLAMPED_PINNED_BETA_L = np.array([3.926602312047919, 7.068582745628732, 10.210176122813031])


@dc.dataclass(frozen=True)
class StaticCase:
    """A static load case: a dead tip load, gravity (with self-weight) and optionally the paper's fixture."""

    name: str
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N, in {C0}, applied at the endpoint
    moment: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N·m, in {C0}
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s², in {C0}; nonzero: self-weight
    fixture_mass: float = 0.0  # kg on the paper's bar
    target: bool = True  # the targets apply (else reported only)
    bending: bool = True  # the tip position error is meaningful (a deflection to compare with)


def _unit(v: tuple[float, float, float]) -> np.ndarray:
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


CASES = (
    StaticCase("combined", force=(3.0, 12.0, -9.0), moment=(1.5, 0.5, -0.8)),
    StaticCase("self-weight", gravity=tuple(9.81 * _unit((0.2, -0.6, -0.77)))),
    StaticCase("paper", gravity=tuple(paper.gravity_C0()), fixture_mass=paper.PAPER_MASSES[1]),
    StaticCase("large", force=tuple(168.0 * _unit((0.0, 0.6, -0.8))), moment=(3.0, 0.0, 0.0), target=False),
    StaticCase("twist", moment=(1.0, 0.0, 0.0), bending=False),
)
TARGETS = {"position": 2e-3, "rotation": 5e-3, "strain": 2e-3, "f1": 1e-3, "f2": 0.05, "f3": 0.05}
"""Largest admissible relative errors (see the module docstring; f2, f3 are this benchmark's addition)."""


def rotation_angle(R: np.ndarray) -> float:
    """|log(R)| (rad)."""
    return math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))


def rod_solution(link: FlexibleLinkParams, case: StaticCase) -> RodSolution:
    """The exact rod under `case`."""
    gravity = np.asarray(case.gravity, dtype=float)
    load = RodLoad(force=np.asarray(case.force, float), moment=np.asarray(case.moment, float))
    if case.fixture_mass:
        load = dc.replace(load, dead_mass=case.fixture_mass, p_CnoB_Cn=paper.p_CnoB_Cn)
    return solve_rod(link, load, gravity_C0=gravity, self_weight=bool(np.any(gravity)))


def make_link(
    link: FlexibleLinkParams, placement: str, num_segments: int, case: StaticCase | None = None
) -> tuple[MultibodyPlant, FlexibleLinkModel]:
    """A finalised plant with the link clamped at {W} (and the case's gravity and fixture)."""
    plant = MultibodyPlant(1e-3)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3) if case is None else np.asarray(case.gravity))
    model = AddFlexibleLink(plant, link, num_segments=num_segments, joint_placement=placement, gauge_markers=False)
    if case is not None and case.fixture_mass:
        AddPaperLoadFixture(plant, model, case.fixture_mass)
    plant.Finalize()
    return plant, model


def static_errors(
    link: FlexibleLinkParams, placement: str, num_segments: int, case: StaticCase, rod: RodSolution
) -> dict[str, float | None]:
    """Relative tip position, tip rotation and gauge-strain errors of the lumped link under `case`."""
    plant, model = make_link(link, placement, num_segments, case)
    context = plant.CreateDefaultContext()
    load = ExternallyAppliedSpatialForce()
    load.body_index = model.bodies[-1].index()
    load.p_BoBq_B = model.endpoint_frame.GetFixedPoseInBodyFrame().translation()
    load.F_Bq_W = SpatialForce(np.asarray(case.moment, float), np.asarray(case.force, float))
    iterations = SolveLinkStaticEquilibrium(plant, context, model, external_forces=[load], max_iterations=1000)
    X = model.calc_X_C0Cn(context)
    deflection = np.linalg.norm(rod.p_C0Cno - [link.length, 0.0, 0.0])
    strains = model.station_strains(context).reshape(-1, 3)
    return {
        "position": float(np.linalg.norm(X.translation() - rod.p_C0Cno) / deflection) if case.bending else None,
        "rotation": rotation_angle(rod.R_C0Cn.T @ X.rotation().matrix()) / rotation_angle(rod.R_C0Cn),
        "strain": float(np.abs(strains - rod.strains()).max() / np.abs(rod.strains()).max()),
        "iterations": iterations,
    }


def bending_modes(link: FlexibleLinkParams, placement: str, num_segments: int, *, pinned: bool = False):
    """The first three bending modes of the lumped link about its straight shape: (frequencies in Hz, shape (3,),
    NaN where the chain has fewer modes; their curvatures at the gauge stations through the link's read-out,
    shape (N_e, 3)). eig(K, M) over the bend-z joints, exact for the lumped model; `pinned` holds the tip's y
    displacement (the modes in the null space of its Jacobian row)."""
    plant, model = make_link(link, placement, num_segments)
    context = plant.CreateDefaultContext()
    v, sign = model.channel_velocities.ravel(), model.channel_signs.ravel()
    M = sign[:, None] * plant.CalcMassMatrix(context)[np.ix_(v, v)] * sign[None, :]  # in the channels' rates
    bend_z = np.arange(2, 3 * num_segments, 3)
    others = np.setdiff1d(np.arange(3 * num_segments), bend_z)
    assert np.abs(M[np.ix_(bend_z, others)]).max() <= 1e-12 * np.abs(M).max()  # decoupled, as the docstring says
    M = M[np.ix_(bend_z, bend_z)]
    K = np.diag(model.joint_stiffness[bend_z])
    Z = np.eye(num_segments)
    if pinned:
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, model.endpoint_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        Z = scipy.linalg.null_space(J[1:2, v[bend_z]] * sign[bend_z])
    omega_squared, modes = scipy.linalg.eigh(Z.T @ K @ Z, Z.T @ M @ Z)
    count = min(3, omega_squared.size)
    f = np.full(3, np.nan)
    f[:count] = np.sqrt(omega_squared[:count]) / (2.0 * math.pi)
    curvatures = np.full((link.num_stations, 3), np.nan)
    curvatures[:, :count] = model.station_weights @ ((Z @ modes[:, :count]) / model.node_weights[:, None])
    return f, curvatures


def beam_mode_curvatures(link: FlexibleLinkParams, s: np.ndarray) -> np.ndarray:
    """Curvature φ_k''(s) of the first three clamped-free Euler–Bernoulli modes, shape (len(s), 3) (any scale)."""
    columns = []
    for beta_L in CLAMPED_FREE_BETA_L:
        b = beta_L / link.length
        sigma = (math.cosh(beta_L) + math.cos(beta_L)) / (math.sinh(beta_L) + math.sin(beta_L))
        columns.append(np.cosh(b * s) + np.cos(b * s) - sigma * (np.sinh(b * s) + np.sin(b * s)))
    return np.column_stack(columns)


def mode_readout_errors(link: FlexibleLinkParams, curvatures: np.ndarray) -> list[float]:
    """Per mode: max over the stations of |c κ_lumped − κ_beam| / max |κ_beam|, c the least-squares scale."""
    exact = beam_mode_curvatures(link, link.station_arc_lengths)
    errors = []
    for k in range(3):
        lumped, beam = curvatures[:, k], exact[:, k]
        if np.any(np.isnan(lumped)):
            errors.append(math.nan)
            continue
        scale = (beam @ beam) / (lumped @ beam)
        errors.append(float(np.abs(scale * lumped - beam).max() / np.abs(beam).max()))
    return errors


def beam_frequencies(link: FlexibleLinkParams, beta_L: np.ndarray) -> np.ndarray:
    """Euler–Bernoulli frequencies (Hz) for the given β_k L."""
    return beta_L**2 / (2.0 * math.pi) * math.sqrt(link.bending_stiffness / (link.mass_per_length * link.length**4))


def _list(x: np.ndarray) -> list[float | None]:
    """JSON-ready: NaN → None."""
    return [None if math.isnan(v) else float(v) for v in x]


def evaluate(link: FlexibleLinkParams, placement: str, num_segments: int, rods: dict[str, RodSolution]) -> dict:
    """Every error of one (placement, N), and which targets it meets."""
    row: dict = {"placement": placement, "num_segments": num_segments, "static": {}}
    for case in CASES:
        row["static"][case.name] = static_errors(link, placement, num_segments, case, rods[case.name])
    free, mode_curvatures = bending_modes(link, placement, num_segments)
    pinned, _ = bending_modes(link, placement, num_segments, pinned=True)
    row["mode_readout_errors"] = _list(np.array(mode_readout_errors(link, mode_curvatures)))
    row["frequencies_hz"] = _list(free)
    row["frequency_errors"] = _list(free / beam_frequencies(link, CLAMPED_FREE_BETA_L) - 1.0)
    row["pinned_frequencies_hz"] = _list(pinned)
    row["pinned_frequency_errors"] = _list(pinned / beam_frequencies(link, CLAMPED_PINNED_BETA_L) - 1.0)
    checks = {}
    for case in CASES:
        if not case.target:
            continue
        for key in ("position", "rotation", "strain"):
            value = row["static"][case.name][key]
            if value is not None:
                checks[f"{case.name} {key} <= {TARGETS[key]:.1%}"] = value <= TARGETS[key]
    for k in range(3):
        key = f"f{k + 1}"
        checks[f"{key} <= {TARGETS[key]:.1%}"] = abs(row["frequency_errors"][k]) <= TARGETS[key]
    row["targets"] = checks
    row["meets_targets"] = all(checks.values())
    return row


def choose_default(rows: list[dict]) -> dict | None:
    """The smallest N that meets every target (Gauss first on a tie)."""
    passing = [r for r in rows if r["meets_targets"]]
    order = {placement: i for i, placement in enumerate(("gauss", "midpoint"))}
    return min(passing, key=lambda r: (r["num_segments"], order[r["placement"]]), default=None)


def _pct(x: float | None) -> str:
    return "-" if x is None or math.isnan(x) else f"{100 * x:+.3f}" if abs(x) < 0.1 else f"{100 * x:+.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--segments", type=int, nargs="+", default=list(SEGMENTS), help="node counts N")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON results file")
    args = parser.parse_args()
    link = FlexibleLinkParams.paper_link()
    start = time.perf_counter()
    rods = {case.name: rod_solution(link, case) for case in CASES}
    rows = [evaluate(link, p, n, rods) for p in JOINT_PLACEMENTS for n in args.segments]

    header = ["placement", "N"]
    for case in CASES:
        header += [
            f"{case.name} {key[:3]}" for key in ("position", "rotation", "strain") if case.bending or key != "position"
        ]
    table = []
    for r in rows:
        cells: list[object] = [r["placement"], r["num_segments"]]
        for case in CASES:
            e = r["static"][case.name]
            cells += [_pct(e[key]) for key in ("position", "rotation", "strain") if case.bending or key != "position"]
        table.append(cells)
    print_table(
        "Static errors (%): tip position / deflection, rotation, max gauge strain error / max strain", header, table
    )
    reference, _ = bending_modes(link, "gauss", REFERENCE_SEGMENTS)
    reference_pinned, _ = bending_modes(link, "gauss", REFERENCE_SEGMENTS, pinned=True)
    free_exact = beam_frequencies(link, CLAMPED_FREE_BETA_L)
    pinned_exact = beam_frequencies(link, CLAMPED_PINNED_BETA_L)
    table = [
        [
            r["placement"],
            r["num_segments"],
            *map(_pct, r["frequency_errors"]),
            *map(_pct, r["pinned_frequency_errors"]),
            *map(_pct, r["mode_readout_errors"]),
            "yes" if r["meets_targets"] else "no",
        ]
        for r in rows
    ]
    table.append(
        [
            "N→∞",
            REFERENCE_SEGMENTS,
            *map(_pct, reference / free_exact - 1),
            *map(_pct, reference_pinned / pinned_exact - 1),
            "",
            "",
            "",
            "",
        ]
    )
    print_table(
        f"Bending frequency errors (%) vs Euler–Bernoulli: clamped-free {np.round(free_exact, 2)} Hz, tip pinned "
        f"{np.round(pinned_exact, 2)} Hz",
        [
            "placement",
            "N",
            "f1",
            "f2",
            "f3",
            "pinned f1",
            "pinned f2",
            "pinned f3",
            "mode 1 κ",
            "mode 2 κ",
            "mode 3 κ",
            "all targets",
        ],
        table,
    )
    chosen = choose_default(rows)
    for r in rows:
        missed = [k for k, ok in r["targets"].items() if not ok]
        verdict = "meets every target" if not missed else "misses " + ", ".join(missed)
        print(f"{r['placement']:8s} N={r['num_segments']:2d}: {verdict}")
    if chosen is None:
        print("\nno (placement, N) meets every target")
    else:
        print(f"\nsmallest meeting every target: {chosen['placement']} N={chosen['num_segments']}")
    code_default = {"joint_placement": DEFAULT_JOINT_PLACEMENT, "num_segments": DEFAULT_NUM_SEGMENTS}
    matches = chosen is not None and (chosen["placement"], chosen["num_segments"]) == tuple(code_default.values())
    print(f"AddFlexibleLink default: {code_default} ({'matches' if matches else 'DIFFERS from'} the measurement)")
    result = {
        "benchmark": "link_accuracy",
        "description": "lumped link vs the exact rod (statics) and Euler–Bernoulli beam theory (frequencies)",
        "drake_version": importlib.metadata.version("drake"),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "cases": [dc.asdict(case) for case in CASES],
        "targets": TARGETS,
        "beam_frequencies_hz": {"clamped_free": free_exact.tolist(), "clamped_pinned": pinned_exact.tolist()},
        "converged_lumped_frequency_errors": {
            "num_segments": REFERENCE_SEGMENTS,
            "clamped_free": _list(reference / free_exact - 1),
            "clamped_pinned": _list(reference_pinned / pinned_exact - 1),
        },
        "rows": rows,
        "chosen": None
        if chosen is None
        else {"placement": chosen["placement"], "num_segments": chosen["num_segments"]},
        "code_default": code_default,
        "code_default_matches": matches,
        "elapsed_s": time.perf_counter() - start,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
