"""Gait parameters: presets, unit parsing, validation and limits (plain Python)."""

from dataclasses import asdict, dataclass, replace
import math
from pathlib import Path

from flipper_control.yaml_file import read_yaml

MODE_STOP, MODE_SWIM, MODE_HOLD = 0, 1, 2   # GaitParams.MODE_*
FIELDS = ('left_spread', 'right_spread', 'closed_spread', 'swing_amplitude', 'push_velocity',
          'recover_velocity', 'glide_duration')
ANGLE_FIELDS = ('left_spread', 'right_spread', 'closed_spread', 'swing_amplitude')
# Phase bounds: shorter than a control tick cannot be commanded (and a tiny one would never
# advance the clock); longer would leave the flipper spread open for minutes.
MIN_SWING_PHASE_S = 0.01
MAX_PHASE_S = 30.0


class GaitError(ValueError):
    """Gait parameters or a preset file that cannot be used; the text says why."""


@dataclass(frozen=True)
class Gait:
    """The plain twin of GaitParams.msg; spreads are total spreads (rad)."""

    mode: int = MODE_STOP
    preset: str = ''
    left_spread: float = 0.0
    right_spread: float = 0.0
    closed_spread: float = 0.0
    swing_amplitude: float = 0.8
    push_velocity: float = 5.0
    recover_velocity: float = 2.0
    glide_duration: float = 0.3

    def with_values(self, **values) -> 'Gait':
        return replace(self, **values)

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def durations(self) -> tuple[float, float, float]:
        """(push, glide, recover) in s."""
        return (self.swing_amplitude / self.push_velocity, self.glide_duration,
                self.swing_amplitude / self.recover_velocity)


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
    """Raise GaitError for NaN, inf, a spread outside [0, pi] or a non-positive rate."""
    for name in FIELDS:
        value = getattr(gait, name)
        if not math.isfinite(value):
            raise GaitError(f'{where}: {name} must be finite, got {value}')
    for name in ('left_spread', 'right_spread', 'closed_spread'):
        if not 0.0 <= getattr(gait, name) <= math.pi:
            raise GaitError(f'{where}: {name}={getattr(gait, name):.4g} rad is outside [0, pi]')
    if gait.mode not in (MODE_STOP, MODE_SWIM, MODE_HOLD):
        raise GaitError(f'{where}: mode {gait.mode} is not STOP (0), SWIM (1) or HOLD (2)')
    if gait.mode == MODE_HOLD:   # swing_amplitude is the held swing angle; no rates used
        if abs(gait.swing_amplitude) > math.pi:
            raise GaitError(f'{where}: the held swing angle must be within [-pi, pi] rad')
        return
    for name in ('push_velocity', 'recover_velocity'):
        if getattr(gait, name) <= 0.0:
            raise GaitError(f'{where}: {name} must be > 0 rad/s')
    if not 0.0 < gait.swing_amplitude <= 2 * math.pi:
        raise GaitError(f'{where}: swing_amplitude must be in (0, 2 pi] rad')
    if not 0.0 <= gait.glide_duration <= MAX_PHASE_S:
        raise GaitError(f'{where}: glide_duration must be within [0, {MAX_PHASE_S:g}] s')
    _check_swing_phases(gait, where)


def _check_swing_phases(gait: Gait, where: str) -> None:
    push, _, recover = gait.durations
    for phase, seconds, rate in (('push', push, 'push_velocity'),
                                 ('recover', recover, 'recover_velocity')):
        if not MIN_SWING_PHASE_S <= seconds <= MAX_PHASE_S:
            raise GaitError(
                f'{where}: the {phase} phase would last {seconds:.3g} s (swing_amplitude / '
                f'{rate}); it must be within [{MIN_SWING_PHASE_S:g}, {MAX_PHASE_S:g}] s')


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
    _check_swing_phases(limited, 'gait after the servo limits')
    return limited, notes


def resolve(gait: Gait, presets: dict[str, Gait]) -> Gait:
    """Expand a preset name (the request's mode is kept); unknown names are an error."""
    if not gait.preset:
        return gait
    if gait.preset not in presets:
        raise GaitError(f'unknown preset {gait.preset!r}; known: {", ".join(sorted(presets))}')
    return presets[gait.preset].with_values(mode=gait.mode)
