"""Gait parameters: presets, unit parsing, validation and limits (plain Python)."""

from dataclasses import asdict, dataclass, replace
import math
from pathlib import Path

from flipper_control.gait.errors import GaitError
from flipper_control.model.stroke import SPREAD_FIELDS, STROKE_FIELDS, StrokeParams
from flipper_control.yaml_file import read_yaml

MODE_STOP, MODE_SWIM, MODE_HOLD = 0, 1, 2   # GaitParams.MODE_*
FIELDS = STROKE_FIELDS
ANGLE_FIELDS = (*SPREAD_FIELDS, 'swing_amplitude')


@dataclass(frozen=True)
class Gait(StrokeParams):
    """The plain twin of GaitParams.msg: a stroke (model/stroke.py), its mode and preset."""

    mode: int = MODE_STOP
    preset: str = ''

    def with_values(self, **values) -> 'Gait':
        return replace(self, **values)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class GaitLimits:
    max_swing_velocity: float      # rad/s, from the calibration's swing servos
    max_swing_amplitude: float     # rad, the calibrated swing travel


def parse_angle(value: object, where: str) -> float:
    """Read an angle: a number is radians; '155 deg' or '1.2 rad' carry their unit."""
    if isinstance(value, bool):
        raise GaitError(f'{where}: expected an angle, got {value!r}')
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        parts = value.split()
        if len(parts) == 2 and parts[1] in ('deg', 'rad'):
            try:
                number = float(parts[0])
            except ValueError:
                pass
            else:
                return math.radians(number) if parts[1] == 'deg' else number
    raise GaitError(f'{where}: expected radians or "<number> deg|rad", got {value!r}')


def _preset_values(path: Path, name: str, raw: dict, defaults: dict) -> dict:
    values = {key: parse_angle(value, f'{path}: presets.{name}.{key}') if key in ANGLE_FIELDS
              else float(value) for key, value in {**defaults, **raw}.items()}
    missing = [f for f in FIELDS if f not in values]
    if missing:
        raise GaitError(f'{path}: presets.{name}: missing {missing} (and no default)')
    return values


def load_presets(path: str | Path) -> dict[str, Gait]:
    """Load config/gaits.yaml (schema-checked), then each preset checked for range."""
    path = Path(path)
    raw = read_yaml(path, GaitError, 'gait presets', schema='gaits')
    defaults = raw.get('defaults') or {}
    presets = {}
    for name, values in raw['presets'].items():
        gait = Gait(mode=MODE_SWIM, preset=name, **_preset_values(path, name, values or {},
                                                                  defaults))
        check_ranges(gait, f'{path}: presets.{name}')
        presets[name] = gait
    return presets


def check_ranges(gait: Gait, where: str = 'gait') -> None:
    """Raise GaitError for a value, mode or swing the gait cannot run (the stroke's checks)."""
    problem = gait.value_problem()
    if problem is None and gait.mode not in (MODE_STOP, MODE_SWIM, MODE_HOLD):
        problem = f'mode {gait.mode} is not STOP (0), SWIM (1) or HOLD (2)'
    if problem is None and gait.mode == MODE_HOLD:   # swing_amplitude = the held swing angle
        if abs(gait.swing_amplitude) > math.pi:
            problem = 'the held swing angle must be within [-pi, pi] rad'
    elif problem is None:
        problem = gait.swing_problem()
    if problem:
        raise GaitError(f'{where}: {problem}')


def apply_limits(gait: Gait, limits: GaitLimits) -> tuple[Gait, list[str]]:
    """Validate, then clip to the servo limits; return the gait in force and what was clipped."""
    check_ranges(gait)
    notes, values = [], {}
    if gait.mode == MODE_HOLD:
        return gait, notes
    for name in ('push_velocity', 'recover_velocity'):
        if getattr(gait, name) > limits.max_swing_velocity:
            values[name] = limits.max_swing_velocity
            notes.append(f'{name} {getattr(gait, name):.3g} rad/s clipped to the swing servo '
                         f'limit max_velocity_rad_s = {limits.max_swing_velocity:.3g} rad/s')
    if gait.swing_amplitude > limits.max_swing_amplitude:
        values['swing_amplitude'] = limits.max_swing_amplitude
        notes.append(f'swing_amplitude {gait.swing_amplitude:.3g} rad clipped to the calibrated '
                     f'swing travel {limits.max_swing_amplitude:.3g} rad')
    limited = gait.with_values(**values)
    check_ranges(limited, 'gait after the servo limits')
    return limited, notes


def resolve(gait: Gait, presets: dict[str, Gait]) -> Gait:
    """Expand a preset name (the request's mode is kept); unknown names are an error."""
    if not gait.preset:
        return gait
    if gait.preset not in presets:
        raise GaitError(f'unknown preset {gait.preset!r}; known: {", ".join(sorted(presets))}')
    return presets[gait.preset].with_values(mode=gait.mode)
