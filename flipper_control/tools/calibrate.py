"""flipper_calibrate: find each servo's pulses on the real robot and write the calibration.

Interactive, in any terminal (keys on screen, works over SSH). The hardware is driven
through the driver core and its I/O thread, as servo_driver drives it: the same clamping,
watchdog and e-stop. Jogging stays inside a safe pulse window that widens only on request,
at a slow Maestro speed limit. Spread joints: mark the closed and fully open pulses, enter
the spread measured on the flipper at two or more pulses, and the tool fits the pulse to
servo-angle line through the model's kinematics and reports the residual. Swing joints:
mark the neutral and end pulses and the end angle. `--check` sweeps each joint slowly
through a calibration and reports commanded against reported angles.
"""

import argparse
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
import select
import shutil
import signal
import sys
import tempfile
import termios
import threading
import time
import tty

import numpy as np
from scipy.optimize import least_squares
import yaml

from flipper_control.hardware.calibration import (
    Calibration,
    JointCalibration,
    JOINTS,
    load_calibration,
)
from flipper_control.hardware.driver_core import DriverConfig, DriverCore
from flipper_control.hardware.driver_io import DriverIO
from flipper_control.hardware.errors import CalibrationError, MaestroError
from flipper_control.hardware.serial_link import SerialLink
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import spread_angle
from flipper_control.stop_signals import STOP_SIGNALS
from flipper_control.tools.arguments import baud_rate, number_in
from flipper_control.yaml_file import config_dir

JOG_SPEED = 20            # Maestro units, (0.25 us)/(10 ms): 500 us/s, a slow, safe jog
START_WINDOW_US = 100.0   # +-, around the file's neutral pulse
WIDEN_US = 100.0
STEPS_US = {'j': -10.0, 'k': 10.0, 'J': -100.0, 'K': 100.0}
PULSE_LIMITS_US = (500.0, 2500.0)   # the calibration schema's bounds
RESEND_S = 0.1            # hold the target under the driver's command watchdog
RESIDUAL_WARN_DEG = 5.0
KEYS = ('keys: 1-4 joint  j/k -/+10 us  J/K -/+100 us  w widen window  c mark closed|neutral  '
        'o mark open|end  m measure (deg)  d direction  f fit  s save  a save as  '
        'space E-STOP  '
        'r reset e-stop  q quit')


@dataclass
class Marks:
    """What the operator marked on one joint (pulses in us, angles in rad)."""

    low: float | None = None       # closed (spread) or neutral (swing)
    high: float | None = None      # fully open (spread) or end (swing)
    direction: int = 1
    measured: list[tuple[float, float]] = field(default_factory=list)   # (pulse, angle)


def line_angle(joint: JointCalibration, pulse_us: float) -> float:
    """Return the joint angle at a pulse on the file's line (extrapolated beyond it)."""
    return joint.to_angle(pulse_us * 4)


def window_joint(joint: JointCalibration, low_us: float, high_us: float) -> JointCalibration:
    """Cut the same pulse-to-angle line to a pulse window, jogged at the slow speed."""
    angles = sorted((line_angle(joint, low_us), line_angle(joint, high_us)))
    neutral = min(max(joint.neutral_rad, angles[0]), angles[1])
    return replace(joint, pulse_min_us=low_us, pulse_max_us=high_us, angle_min_rad=angles[0],
                   angle_max_rad=angles[1], neutral_rad=neutral, speed=JOG_SPEED)


def fit_spread(points: list[tuple[float, float]], geometry) -> tuple[float, float, np.ndarray]:
    """Fit servo angle = slope * (pulse - p0) so the model's spread meets the measured ones.

    Return (p0 in us, slope in rad/us, residuals in rad); needs two or more points.
    """
    pulses, spreads = np.array(points).T
    guess_slope = (math.pi / 2) / 1000.0 * (1 if spreads[-1] >= spreads[0] else -1)

    def residual(x: np.ndarray) -> np.ndarray:
        servo = np.clip(x[1] * (pulses - x[0]), geometry.servo_min, geometry.servo_max)
        return spread_angle(geometry, servo) - spreads

    fit = least_squares(residual, x0=[pulses.min(), guess_slope], x_scale=[100.0, 1e-3])
    return float(fit.x[0]), float(fit.x[1]), residual(fit.x)


def joint_from_marks(joint: JointCalibration, marks: Marks, geometry) -> tuple[
        JointCalibration, str]:
    """Return the joint calibrated from the marks (and the fit), and how good it is."""
    if 'spread' in joint.name and len(marks.measured) >= 2:
        p0, slope, residuals = fit_spread(marks.measured, geometry)
        ends = sorted((p0, p0 + (math.pi / 2) / slope))
        worst = math.degrees(float(np.max(np.abs(residuals))))
        note = (f'fit: residual max {worst:.1f} deg over {len(residuals)} points'
                + (f' (over {RESIDUAL_WARN_DEG:g}: check the gear train and the toe bones)'
                   if worst > RESIDUAL_WARN_DEG else ''))
        return replace(joint, pulse_min_us=round(ends[0], 1), pulse_max_us=round(ends[1], 1),
                       angle_min_rad=0.0, angle_max_rad=math.pi / 2, neutral_rad=0.0,
                       direction=1 if slope > 0 else -1), note
    if marks.low is None or marks.high is None:
        return joint, 'not marked: kept as it was'
    ends = sorted((marks.low, marks.high))
    if 'spread' in joint.name:
        return replace(joint, pulse_min_us=ends[0], pulse_max_us=ends[1], angle_min_rad=0.0,
                       angle_max_rad=math.pi / 2, neutral_rad=0.0,
                       direction=marks.direction), 'from the closed and open marks'
    end_angle = marks.measured[-1][1] if marks.measured else joint.angle_max_rad
    per_rad = (marks.high - marks.low) / end_angle
    pulses = sorted((marks.low + joint.angle_min_rad * per_rad,
                     marks.low + joint.angle_max_rad * per_rad))
    return replace(joint, pulse_min_us=round(pulses[0], 1), pulse_max_us=round(pulses[1], 1),
                   direction=1 if per_rad > 0 else -1), 'from the neutral and end marks'


def output_problem(path: Path) -> str | None:
    """Say why a calibration could not be written at path, before any jogging starts."""
    if path.is_dir():
        return f'{path} is a directory: name a file'
    if not path.parent.is_dir():
        return f'folder {path.parent} does not exist'
    try:   # what the save will do: a new file in that folder
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f'.{path.name}.'):
            pass
    except OSError as error:
        return f'cannot write in {path.parent}: {error.strerror}'
    return None


def write_calibration(path: Path, calibration: Calibration) -> Path | None:
    """Write, validate by loading it back, then replace path; keep the old file as .bak.

    The file is written beside path and renamed over it only once valid, so a full disk or
    a bad value leaves the old file as it was. Raises CalibrationError on any failure.
    """
    document = {'joints': {name: {key: getattr(joint, key) for key in (
        'channel', 'pulse_min_us', 'pulse_max_us', 'angle_min_rad', 'angle_max_rad',
        'neutral_rad', 'direction', 'speed', 'acceleration', 'max_velocity_rad_s')}
        for name, joint in calibration.joints.items()}}
    text = ('# Written by flipper_calibrate; the previous file is kept as .bak\n'
            + yaml.safe_dump(document, sort_keys=False))
    backup = path.with_name(path.name + '.bak') if path.is_file() else None
    draft = path.with_name(f'.{path.name}.draft')
    try:
        draft.write_text(text)
        load_calibration(draft)   # raises CalibrationError naming the field if not valid
        if backup:
            shutil.copy2(path, backup)
        os.replace(draft, path)
    except OSError as error:
        raise CalibrationError(f'cannot write {path}: {error.strerror or error}') from None
    finally:
        draft.unlink(missing_ok=True)
    return backup


class Rig:
    """The driver core and its I/O thread on the port: all the tool touches."""

    def __init__(self, port: str, baud: int, calibration: Calibration) -> None:
        self.lock = threading.Lock()
        self.reported: dict[str, float] = {}
        self.core = DriverCore(calibration, DriverConfig(command_timeout_s=1.0))
        link = SerialLink(port, baud)
        link.open()
        self.core.connected_at(time.monotonic())
        self.io = DriverIO(self.core, link, self.lock, 0.05, 0.1, self.reported.update,
                           lambda level, text: None)
        self.io.start()
        with self.lock:
            self.core.activate()

    def send(self, angles: dict[str, float]) -> None:
        values = tuple(angles[name] * (2 if 'spread' in name else 1) for name in JOINTS)
        with self.lock:   # the core takes total spreads; a spread joint angle is half
            self.core.command(values, time.monotonic())
        self.io.wake()

    def use(self, calibration: Calibration) -> None:
        with self.lock:
            self.core.use_calibration(calibration)

    def estop(self) -> None:
        with self.lock:
            self.core.estop('flipper_calibrate: e-stop key')
        self.io.wake()

    def reset_estop(self) -> None:
        with self.lock:
            self.core.reset_estop(time.monotonic())

    def close(self) -> None:
        with self.lock:
            self.core.pulses_off()
        self.io.wake()
        time.sleep(0.1)   # the pulses-off frame leaves before the port closes
        self.io.stop()


class Session:
    """The interactive screen: one joint selected, its pulse jogged inside its window."""

    def __init__(self, rig: Rig, calibration: Calibration, output: Path, geometry,
                 keys, screen) -> None:
        self.rig, self.file, self.output, self.geometry = rig, calibration, output, geometry
        self.keys, self.screen = keys, screen
        self.selected = JOINTS[0]
        neutral = {n: j.to_target(j.neutral_rad) / 4 for n, j in calibration.joints.items()}
        self.pulse = dict(neutral)
        self.window = {n: (max(p - START_WINDOW_US, PULSE_LIMITS_US[0]),
                           min(p + START_WINDOW_US, PULSE_LIMITS_US[1]))
                       for n, p in neutral.items()}
        self.marks = {name: Marks() for name in JOINTS}
        self.status = 'jog the selected joint; its window widens only with w'
        self._apply_windows()

    def _apply_windows(self) -> None:
        self.rig.use(Calibration({n: window_joint(j, *self.window[n])
                                  for n, j in self.file.joints.items()}))

    def _send(self) -> None:
        self.rig.send({n: line_angle(self.file.joints[n], p) for n, p in self.pulse.items()})

    def draw(self) -> None:
        name, joint = self.selected, self.file.joints[self.selected]
        low, high = self.window[name]
        reported = self.rig.reported.get(name, math.nan)
        marks = self.marks[name]
        measured = [(pulse, round(math.degrees(angle), 1)) for pulse, angle in marks.measured]
        lines = [
            'flipper_calibrate' + ('   *** E-STOP: pulses off (r resets) ***'
                                   if self.rig.core.estopped else ''),
            '  '.join(f'[{i + 1}] {n}' + (' <' if n == name else '')
                      for i, n in enumerate(JOINTS)),
            f'{name}: channel {joint.channel}  pulse {self.pulse[name]:.1f} us  window '
            f'{low:.0f}-{high:.0f} us  reported {math.degrees(reported):.1f} deg',
            f'marks: {"closed" if "spread" in name else "neutral"} {marks.low}  '
            f'{"open" if "spread" in name else "end"} {marks.high}  direction '
            f'{marks.direction:+d}  measured (us, deg) {measured}',
            KEYS, f'status: {self.status}']
        self.screen.write('\x1b[2J\x1b[H' + '\r\n'.join(lines) + '\r\n')
        self.screen.flush()

    def run(self) -> None:
        last_send = 0.0
        while True:
            self.draw()
            key = self.keys.read(RESEND_S)
            if time.monotonic() - last_send >= RESEND_S or key:
                self._send()
                last_send = time.monotonic()
            if key and self.handle(key) == 'quit':
                return

    def handle(self, key: str) -> str | None:
        name = self.selected
        if key == 'q':
            return 'quit'
        if key == ' ':
            self.rig.estop()
            self.status = 'E-STOP: pulses off'
        elif key == 'r':
            self.rig.reset_estop()
            self.status = f'e-stop reset: holding {self.pulse[name]:.1f} us again'
        elif self.rig.core.estopped and key in (*STEPS_US, 'w'):
            self.status = 'E-STOP latched: r resets it before any jog'
        elif key in ('1', '2', '3', '4'):
            self.selected = JOINTS[int(key) - 1]
        elif key in STEPS_US:
            low, high = self.window[name]
            wanted = self.pulse[name] + STEPS_US[key]
            self.pulse[name] = min(max(wanted, low), high)
            if self.pulse[name] != wanted:
                self.status = f'at the window edge {self.pulse[name]:.0f} us (w widens it)'
        elif key == 'w':
            low, high = self.window[name]
            self.window[name] = (max(low - WIDEN_US, PULSE_LIMITS_US[0]),
                                 min(high + WIDEN_US, PULSE_LIMITS_US[1]))
            self._apply_windows()
            self.status = f'window {self.window[name][0]:.0f}-{self.window[name][1]:.0f} us'
        elif key in ('c', 'o'):
            setattr(self.marks[name], 'low' if key == 'c' else 'high', self.pulse[name])
            self.status = f'marked {self.pulse[name]:.1f} us'
        elif key == 'd':
            self.marks[name].direction *= -1
        elif key == 'm':
            self._measure(name)
        elif key == 'f':
            self.status = joint_from_marks(self.file.joints[name], self.marks[name],
                                           self.geometry)[1]
        elif key == 's':
            self._save()
        elif key == 'a':
            self._save_as()
        return None

    def _save_as(self) -> None:
        self.screen.write('\r\nsave to (path), Enter: ')
        self.screen.flush()
        path = Path(self.keys.line(self.screen)).expanduser()
        problem = output_problem(path)
        if problem:
            self.status = f'not saved: {problem}'
            return
        self.output = path
        self._save()

    def _measure(self, name: str) -> None:
        what = 'spread measured on the flipper' if 'spread' in name else 'swing end angle'
        self.screen.write(f'\r\n{what} at {self.pulse[name]:.1f} us (deg), Enter: ')
        self.screen.flush()
        text = self.keys.line(self.screen)
        try:
            degrees = float(text)
        except ValueError:
            self.status = f'not a number: {text!r}'
            return
        if not math.isfinite(degrees) or abs(degrees) > 360:
            self.status = f'{degrees} deg is not an angle'
            return
        self.marks[name].measured.append((self.pulse[name], math.radians(degrees)))
        self.status = f'measured {degrees:g} deg at {self.pulse[name]:.1f} us'

    def _save(self) -> None:
        joints, notes = {}, []
        for name, joint in self.file.joints.items():
            joints[name], note = joint_from_marks(joint, self.marks[name], self.geometry)
            notes.append(f'{name}: {note}')
        try:
            backup = write_calibration(self.output, Calibration(joints))
        except CalibrationError as error:
            self.status = (f'not saved: {error}; the marks are kept: s retries, a saves to '
                           'another path')
            return
        self.status = (f'saved {self.output}' + (f' (old file: {backup})' if backup else '')
                       + '; ' + '; '.join(notes))


class Keys:
    """Single keys from a terminal in raw mode (or a pipe), with a timeout."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.fd = stream.fileno()
        self._saved = termios.tcgetattr(self.fd) if stream.isatty() else None

    def __enter__(self) -> 'Keys':
        if self._saved is not None:
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read(self, timeout_s: float) -> str:
        ready, _, _ = select.select([self.fd], [], [], timeout_s)
        if not ready:
            return ''
        data = os.read(self.fd, 1)
        if not data:
            raise EOFError
        return data.decode(errors='replace')

    def line(self, echo) -> str:
        text = ''
        while (key := self.read(60.0)) not in ('\r', '\n', ''):
            text = text[:-1] if key in ('\x7f', '\b') else text + key
            echo.write(key)
            echo.flush()
        return text.strip()


def check(rig: Rig, calibration: Calibration, steps: int, hold_s: float) -> list[str]:
    """Sweep each joint through its range and back; report commanded vs reported (deg)."""
    slow = Calibration({n: replace(j, speed=JOG_SPEED) for n, j in calibration.joints.items()})
    rig.use(slow)
    neutral = {n: j.neutral_rad for n, j in slow.joints.items()}
    report = []
    for name, joint in slow.joints.items():
        sweep = np.linspace(joint.angle_min_rad, joint.angle_max_rad, steps)
        errors = []
        for angle in [*sweep, *sweep[::-1]]:
            end = time.monotonic() + hold_s
            while time.monotonic() < end:
                rig.send({**neutral, name: float(angle)})
                time.sleep(min(RESEND_S, hold_s))
            errors.append(abs(rig.reported.get(name, math.nan) - angle))
        worst = math.degrees(max(errors))
        report.append(f'{name}: {2 * steps} points over {math.degrees(joint.angle_min_rad):.1f}'
                      f'..{math.degrees(joint.angle_max_rad):.1f} deg, reported within '
                      f'{worst:.1f} deg of commanded')
        rig.send(neutral)
    return report


def _interrupt(signum: int, _frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='flipper_calibrate', description=__doc__.split(
        '\n')[0])
    parser.add_argument('--port', required=True, help='the Maestro command port')
    parser.add_argument('--baud', type=baud_rate, default=115200)
    parser.add_argument('--calibration', default=str(config_dir() / 'calibration.yaml'),
                        help='the calibration to start from (and --check)')
    parser.add_argument('--output', help='where to write (default: --calibration; the old '
                        'file is kept as .bak)')
    parser.add_argument('--check', action='store_true', help='sweep and report, no editing')
    parser.add_argument('--check-steps', type=number_in(2, 1000, kind=int), default=11,
                        help='points from one end of each joint to the other')
    parser.add_argument('--check-hold-s', type=number_in(0.01, 60.0, 's'), default=0.5,
                        help='how long each point is held before it is read')
    args = parser.parse_args(argv)
    output = Path(args.output or args.calibration)
    problem = None if args.check else (
        'stdin is closed: the session reads keys from a terminal (--check needs none)'
        if sys.stdin is None or sys.stdin.closed else output_problem(output))
    if problem:
        print(f'flipper_calibrate: error: {problem}', file=sys.stderr)
        return 2
    try:
        calibration = load_calibration(args.calibration)
        rig = Rig(args.port, args.baud, calibration)
    except (CalibrationError, MaestroError) as error:
        print(f'flipper_calibrate: error: {error}', file=sys.stderr)
        return 2
    for number in STOP_SIGNALS:   # a kill or a closed terminal stops pulses as Ctrl-C does
        signal.signal(number, _interrupt)
    try:
        if args.check:
            print('\n'.join(check(rig, calibration, args.check_steps, args.check_hold_s)))
            return 0
        with Keys(sys.stdin) as keys:
            Session(rig, calibration, output, load_geometry(), keys, sys.stdout).run()
    except (KeyboardInterrupt, EOFError):
        pass
    finally:
        rig.close()   # pulses off before the port closes
    print('\r\nflipper_calibrate: pulses off, port closed')
    return 0


if __name__ == '__main__':
    sys.exit(main())
