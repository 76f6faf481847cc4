"""Flipper geometry and constants, loaded and validated from config/flipper_geometry.yaml.

An overlay (flipper_model fit's output) replaces some of its constants: the merged mapping is
checked by the same schema and the same model run as the file alone.
"""

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from flipper_control.model.errors import GeometryError, ModelError
from flipper_control.yaml_file import check_schema, config_dir, read_yaml

DEFAULT_GEOMETRY_FILE = 'flipper_geometry.yaml'


@dataclass(frozen=True)
class Membrane:
    mu_pa: tuple[float, ...]
    alpha: tuple[float, ...]
    thickness_m: float
    unit_width_m: float
    design_end_force_n: tuple[float, float, float, float]


@dataclass(frozen=True)
class Water:
    density_kg_m3: float
    viscosity_pa_s: float
    drag_coefficient: float
    drag_coefficient_above_limit: float
    reynolds_limit: float
    force_form: str
    incidence_angle_rad: float
    flow_form: str
    current_acts_on: str    # body_and_flippers, or flippers (the body feels no current)

    @property
    def force_factor(self) -> float:
        """1 for the paper's form (eqs. 21-22 as printed), 1/2 for the textbook form."""
        return 1.0 if self.force_form == 'paper' else 0.5


@dataclass(frozen=True)
class Body:
    mass_kg: float
    added_mass_kg: float
    drag_coefficient: float
    frontal_area_m2: float
    flipper_lateral_offset_m: float
    hull_length_m: float
    hull_beam_m: float
    cross_flow_drag_coefficient: float


@dataclass(frozen=True)
class Geometry:
    """Everything the model needs; lengths in m, angles in rad."""

    toe_a: float
    toe_b: float
    toe_c: float
    toe_e: float
    toe_f: float
    gear_ratio: float
    pivot_offset: float
    servo_min: float
    servo_max: float
    flipper_width: float
    swing_radius: float
    membrane: Membrane
    water: Water
    body: Body
    rated_torque_nm: float
    servo_speed_rad_s: float
    # Excluded from hashing so a Geometry can key the model's caches.
    flipper_types: dict = field(default_factory=dict, hash=False, compare=False)
    # The schema-checked mapping this was built from (with_values rebuilds from it).
    source: dict = field(default_factory=dict, hash=False, compare=False, repr=False)

    def with_pivot_offset(self, pivot_offset: float) -> 'Geometry':
        """Return a copy with another L1 (used when fitting it)."""
        return replace(self, pivot_offset=pivot_offset,
                       source={**self.source, 'pivot_offset_m': pivot_offset})

    def value(self, name: str) -> float:
        """Return the constant at a dotted path of the geometry file, e.g. 'body.mass_kg'."""
        value = self.source
        for part in name.split('.'):
            value = value[part]
        return float(value)

    def with_values(self, values: dict[str, float]) -> 'Geometry':
        """Return a copy with the constants at dotted paths replaced.

        No schema check: a fit keeps them within its bounds.
        """
        return _build(merged(self.source, nested(values)))


def nested(values: dict[str, float]) -> dict:
    """{'body.mass_kg': 2.0} -> {'body': {'mass_kg': 2.0}}: a geometry file's layout."""
    tree: dict = {}
    for name, value in values.items():
        *parents, leaf = name.split('.')
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = value
    return tree


def merged(base: dict, overlay: dict) -> dict:
    """Return a deep copy of base with overlay's leaves in place of its own."""
    result = copy.deepcopy(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(result.get(key), dict):
            result[key] = merged(result[key], value)
        else:
            result[key] = value
    return result


def check_overlay(overlay: dict, base: dict, prefix: str = '') -> None:
    """Raise GeometryError for an overlay leaf the base file lacks, or one on a section."""
    for key, value in overlay.items():
        path = f'{prefix}{key}'
        if not isinstance(base, dict) or key not in base:
            raise GeometryError(f'{path} is not a constant of the geometry file')
        if isinstance(value, dict):
            check_overlay(value, base[key], f'{path}.')
        elif isinstance(base[key], dict):
            raise GeometryError(f'{path} is a section of the geometry file, not a constant')


def _build(raw: dict) -> Geometry:
    """Build a Geometry from a schema-checked mapping (every type and range holds)."""
    toes, membrane, servo = raw['toe_lengths_m'], raw['membrane'], raw['servo']
    return Geometry(
        toe_a=toes['a'], toe_b=toes['b'], toe_c=toes['c'], toe_e=toes['e'], toe_f=toes['f'],
        gear_ratio=raw['gear_ratio'], pivot_offset=float(raw.get('pivot_offset_m', 0.0)),
        servo_min=float(raw['servo_range_rad'][0]), servo_max=float(raw['servo_range_rad'][1]),
        flipper_width=raw['flipper_width_m'], swing_radius=raw['swing_radius_m'],
        membrane=Membrane(
            mu_pa=tuple(membrane['mu_pa']), alpha=tuple(membrane['alpha']),
            thickness_m=membrane['thickness_m'], unit_width_m=membrane['unit_width_m'],
            design_end_force_n=tuple(membrane['design_end_force_n'])),
        water=Water(**raw['water']),
        body=Body(**raw['body']),
        rated_torque_nm=servo['rated_torque_nm'], servo_speed_rad_s=servo['speed_rad_s'],
        flipper_types=raw['flipper_types'],
        source=raw,
    )


def _check_cross_fields(path: Path, raw: dict) -> None:
    low, high = raw['servo_range_rad']
    if low >= high:
        raise GeometryError(f'{path}: servo_range_rad: min {low} must be < max {high}')
    membrane = raw['membrane']
    if len(membrane['mu_pa']) != len(membrane['alpha']):
        raise GeometryError(f'{path}: membrane.mu_pa and membrane.alpha must have one length '
                            '(the Ogden order)')


def _check_model_runs(path: Path, geometry: Geometry) -> None:
    """Evaluate the model across the servo range: values that load must also estimate."""
    from flipper_control.model.estimate import estimate_pair  # estimate imports this module
    try:
        with np.errstate(all='raise'):   # an inf or NaN on the way is a FloatingPointError
            for servo in (geometry.servo_min, (geometry.servo_min + geometry.servo_max) / 2,
                          geometry.servo_max):
                pair = estimate_pair(geometry, (servo, servo), (5.0, -5.0), (0.0, 0.0))
                if not np.isfinite(pair.net_force):
                    raise ModelError(f'net force {pair.net_force} at servo {servo:.3f} rad')
    except (ModelError, ValueError, ArithmeticError) as error:
        raise GeometryError(f'{path}: the model cannot use these values: {error}') from error


OVERLAY_RECORD = 'fit'   # an overlay's record of the fit that made it, not a constant


def read_overlay(path: str | Path, base: dict) -> dict:
    """Return the constants of an overlay file; GeometryError for one the base lacks."""
    raw = read_yaml(Path(path), GeometryError, 'geometry overlay')
    if not isinstance(raw, dict):
        raise GeometryError(f'{path}: a geometry overlay is a mapping of constants')
    raw.pop(OVERLAY_RECORD, None)
    try:
        check_overlay(raw, base)
    except GeometryError as error:
        raise GeometryError(f'{path}: {error}') from error
    return raw


def load_geometry(path: str | Path | None = None,
                  overlay: str | Path | None = None) -> Geometry:
    """Load and validate a geometry file (default: config/flipper_geometry.yaml).

    With an overlay (flipper_model fit's output), its constants replace the file's.
    """
    path = Path(path) if path else config_dir() / DEFAULT_GEOMETRY_FILE
    raw = read_yaml(path, GeometryError, 'geometry file', schema='flipper_geometry')
    if overlay:
        path = Path(overlay)
        raw = merged(raw, read_overlay(path, raw))
        check_schema(raw, 'flipper_geometry', str(path), GeometryError)
    _check_cross_fields(path, raw)
    geometry = _build(raw)
    _check_model_runs(path, geometry)
    return geometry
