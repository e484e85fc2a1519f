"""The description of a strain-gauged flexible link: geometry, material and gauge stations.

`FlexibleLinkParams` is a plain dataclass so that `pydrake.common.yaml.yaml_load_typed` can load it; it is
validated on construction (`__post_init__`) and again after loading, and every derived quantity (section
stiffnesses, mass per length, active radii) is a read-only property. Units are SI throughout.
(No `from __future__ import annotations` here: the YAML loader reads the field types at run time.)
"""

import dataclasses as dc
import math
import typing
from pathlib import Path

import numpy as np

from flexdrake.checks import is_finite_real

__all__ = ["FlexibleLinkParams"]


def _fail(key: str, value: object, rule: str) -> typing.NoReturn:
    raise ValueError(f"FlexibleLinkParams: {key}={value!r} is invalid: {rule}")


def _finite_positive(key: str, value: object) -> float:
    if not is_finite_real(value) or value <= 0.0:  # type: ignore[operator]
        _fail(key, value, "expected a finite positive number")
    return float(value)  # type: ignore[arg-type]


@dc.dataclass
class FlexibleLinkParams:
    """A cylindrical (tube or solid rod) flexible link with N_e strain-gauge stations.

    Every station measures the channels [ε_α, ε_y, ε_z] (torsion shear strain, bending strain of the +z fibre,
    bending strain of the −y fibre; see math.md section 1). Defaults are the paper's link.
    """

    length: float = 1.4
    """L, arc length of the neutral axis from the clamp {C0} to the endpoint {Cn} (m)."""
    outer_diameter: float = 0.0254
    """D_o (m)."""
    inner_diameter: float = 0.02261
    """D_i (m); 0 for a solid rod."""
    youngs_modulus: float = 70.0e9
    """E (Pa)."""
    shear_modulus: float = 26.3e9
    """G (Pa)."""
    density: float = 2700.0
    """ρ (kg/m³)."""
    gauge_positions: list[float] = dc.field(default_factory=lambda: [0.15, 0.5, 0.85, 1.2])
    """Arc length s_i of each station from the base (m), in the order of the strain channels."""
    curvature_order: list[int] | int = 2
    """Polynomial order n_k of the curvature fit, for x, y, z alike or as [n_x, n_y, n_z]."""
    gauge_radius: list[float] | float | int | None = None
    """Active radius c (m): scalar or [c_α, c_y, c_z]; None means outer_diameter / 2."""

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_yaml(cls, path: str | Path, *, child_name: str | None = None) -> "FlexibleLinkParams":
        """Loads and validates a link file (the keys of `models/links/paper_link.yaml`)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"FlexibleLinkParams.from_yaml: no such file {str(path)!r}")
        return cls.from_yaml_string(path.read_text(), child_name=child_name, source=str(path))

    @classmethod
    def from_yaml_string(
        cls, data: str, *, child_name: str | None = None, source: str = "<string>"
    ) -> "FlexibleLinkParams":
        """Loads and validates link parameters from YAML text; unknown keys are an error."""
        from pydrake.common.yaml import yaml_load, yaml_load_typed

        try:
            raw = yaml_load(data=data)
        except Exception as e:  # the YAML parser's own errors (yaml.YAMLError and friends)
            raise ValueError(f"FlexibleLinkParams: {source} is not valid YAML: {e}") from e
        if child_name is not None:
            if not isinstance(raw, dict) or child_name not in raw:
                raise ValueError(f"FlexibleLinkParams: {source} has no entry {child_name!r}")
            raw = raw[child_name]
        if not isinstance(raw, dict):
            raise ValueError(f"FlexibleLinkParams: {source} must hold a mapping of keys, got {raw!r}")
        known = {f.name for f in dc.fields(cls)}
        for key in raw:
            if key not in known:
                _fail(key, raw[key], f"unknown key in {source}; expected one of {sorted(known)}")
        try:
            loaded = yaml_load_typed(schema=cls, data=data, child_name=child_name)
        except (RuntimeError, ValueError, TypeError) as e:  # e.g. `length: abc` (could not convert to float)
            bad = {
                key: value
                for key, value in raw.items()
                if isinstance(value, str) or (isinstance(value, list) and any(isinstance(v, str) for v in value))
            }
            which = f" ({', '.join(f'{k}={v!r}' for k, v in bad.items())}: expected numbers)" if bad else ""
            raise ValueError(f"FlexibleLinkParams: cannot load {source}{which}: {e}") from e
        # yaml_load_typed fills a default instance field by field; re-validate the result.
        return dc.replace(loaded)

    # --------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raises ValueError naming the key, the value and the rule of the first violation."""
        for key in ("length", "outer_diameter", "youngs_modulus", "shear_modulus", "density"):
            _finite_positive(key, getattr(self, key))
        d_i = self.inner_diameter
        if not is_finite_real(d_i) or d_i < 0:
            _fail("inner_diameter", d_i, "expected a finite number >= 0 (0 for a solid rod)")
        if d_i >= self.outer_diameter:
            _fail("inner_diameter", d_i, f"must be smaller than outer_diameter={self.outer_diameter!r}")
        positions = self.gauge_positions
        try:
            s = np.asarray(positions, dtype=float)
        except (TypeError, ValueError):
            _fail("gauge_positions", positions, "expected a list of numbers (m)")
        if s.ndim != 1 or s.size == 0:
            _fail("gauge_positions", positions, "expected a non-empty list of arc lengths (m)")
        if not np.all(np.isfinite(s)) or np.any(s < 0) or np.any(s > self.length):
            _fail("gauge_positions", positions, f"every station must lie in [0, length={self.length!r}]")
        if np.unique(s).size != s.size:
            _fail("gauge_positions", positions, "stations must be distinct (duplicate arc length)")
        orders = self.curvature_orders  # validates curvature_order
        if s.size < max(orders) + 1:
            _fail(
                "gauge_positions",
                positions,
                f"{s.size} distinct stations cannot fit a curvature polynomial of order {max(orders)}; "
                f"need at least curvature_order + 1 = {max(orders) + 1}",
            )
        if s.size < 2:
            _fail(
                "gauge_positions",
                positions,
                "the endpoint wrench (6 unknowns) needs at least 2 stations of 3 channels; got 1",
            )
        _ = self.active_radii  # validates gauge_radius

    # ------------------------------------------------------------ derived data
    @property
    def num_stations(self) -> int:
        """N_e, the number of gauge stations."""
        return len(self.gauge_positions)

    @property
    def station_arc_lengths(self) -> np.ndarray:
        """s_i of the stations, shape (N_e,), in m."""
        return np.asarray(self.gauge_positions, dtype=float)

    @property
    def curvature_orders(self) -> tuple[int, int, int]:
        """(n_x, n_y, n_z)."""
        value = self.curvature_order
        items = value if isinstance(value, (list, tuple)) else [value] * 3
        if len(items) != 3:
            _fail("curvature_order", value, "expected one integer or a list of three [n_x, n_y, n_z]")
        out = []
        for n in items:
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
                _fail("curvature_order", value, "expected integers >= 0")
            out.append(int(n))
        return (out[0], out[1], out[2])

    @property
    def active_radii(self) -> np.ndarray:
        """[c_α, c_y, c_z] in m, shape (3,)."""
        value = self.gauge_radius
        if value is None:
            return np.full(3, self.outer_diameter / 2.0)
        items = value if isinstance(value, (list, tuple)) else [value] * 3
        if len(items) != 3:
            _fail("gauge_radius", value, "expected null, one number or a list of three [c_alpha, c_y, c_z]")
        return np.array([_finite_positive("gauge_radius", c) for c in items])

    @property
    def area(self) -> float:
        """Cross-section area A (m²)."""
        return math.pi / 4.0 * (self.outer_diameter**2 - self.inner_diameter**2)

    @property
    def second_moment_of_area(self) -> float:
        """I = I_y = I_z of the round section (m⁴)."""
        return math.pi / 64.0 * (self.outer_diameter**4 - self.inner_diameter**4)

    @property
    def polar_moment_of_area(self) -> float:
        """J = 2 I of the round section (m⁴)."""
        return 2.0 * self.second_moment_of_area

    @property
    def bending_stiffness(self) -> float:
        """EI_y = EI_z (N·m²)."""
        return self.youngs_modulus * self.second_moment_of_area

    @property
    def torsional_stiffness(self) -> float:
        """GJ (N·m²)."""
        return self.shear_modulus * self.polar_moment_of_area

    @property
    def section_stiffness(self) -> np.ndarray:
        """K = [GJ, EI_y, EI_z] so that the section moment is N = K κ (N·m²), shape (3,)."""
        ei = self.bending_stiffness
        return np.array([self.torsional_stiffness, ei, ei])

    @property
    def strain_to_moment(self) -> np.ndarray:
        """The diagonal of C_e = diag(GJ/c_α, EI_y/c_y, EI_z/c_z), so that N = C_e ε (N·m), shape (3,)."""
        return self.section_stiffness / self.active_radii

    @property
    def mass_per_length(self) -> float:
        """q = ρ A (kg/m)."""
        return self.density * self.area

    @property
    def mass(self) -> float:
        """Total mass of the link (kg)."""
        return self.mass_per_length * self.length
