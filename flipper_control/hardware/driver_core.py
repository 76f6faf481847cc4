"""The servo driver's logic without ROS: safety state, commands -> frames, feedback checks.

A ros2_control-style hardware component in plain Python. Events (command, estop, lock,
link changes, lifecycle) and step(now) change the state; output(now) says which bytes the
port owner writes. Time is passed in (the node uses time.monotonic()), so every safety rule
is tested without processes or sleeping.

Safety rules (docs/hardware.md):
- no pulse after an e-stop until reset_estop succeeds; reset is refused while a seen
  estop_lock publisher is true or silent beyond estop_lock_timeout_s;
- with require_estop_lock, no activation (so no pulse) before an estop_lock is heard;
- once commanded, silence beyond command_timeout_s puts the safe pose out at the next step;
- after a reconnect the device gets the setup frames, then the target the rules allow now.
"""

from collections import deque
from dataclasses import dataclass
from enum import Enum, IntEnum
import math

from flipper_control.hardware.calibration import Calibration, JOINTS
from flipper_control.hardware.protocol import (
    Command,
    decode_u16,
    encode,
    Frame,
    MaestroErrorBits,
    REPLY_LENGTH,
    set_multiple_targets,
)
from flipper_control.model.kinematics import servo_of_spread

PULSES_OFF = (0,) * len(JOINTS)
# A reported pulse may overshoot the calibrated window by this much (quarter-us) before it
# counts as an invalid reply: the Maestro ramps between targets we sent, inside the window.
REPLY_MARGIN_QUS = 200
VALID_ERROR_BITS = sum(MaestroErrorBits)
LATENCY_WINDOW = 2000
# Accepted commands not yet written (the I/O thread was busy): each gets its own frame, in
# order, so none is lost; beyond this many, the oldest are dropped and counted.
MAX_QUEUED_COMMANDS = 16
FEEDBACK_REPLY_LENGTH = (len(JOINTS) * REPLY_LENGTH[Command.GET_POSITION]
                         + REPLY_LENGTH[Command.GET_ERRORS])   # 4 positions, then the errors


class DriverState(Enum):
    INACTIVE = 'inactive'           # configured, not accepting commands
    ACTIVE = 'active'
    SAFE_POSE = 'safe_pose'         # command timeout: flippers closed, swing neutral
    ESTOPPED = 'estopped'           # latched: pulses off until reset_estop
    DISCONNECTED = 'disconnected'   # port lost; the other rules still apply on return


class Health(IntEnum):
    """Diagnostic levels, numerically equal to diagnostic_msgs/DiagnosticStatus."""

    OK = 0
    WARN = 1
    ERROR = 2


class CommandOutcome(Enum):
    ACCEPTED = 'accepted'
    IGNORED = 'ignored'     # inactive or e-stopped
    REJECTED = 'rejected'   # NaN/inf value
    STALE = 'stale'         # header stamp too far from the driver's clock


@dataclass(frozen=True)
class DriverConfig:
    command_timeout_s: float = 0.25
    estop_lock_timeout_s: float = 0.5
    park_s: float = 0.5             # safe pose held this long before pulses stop
    command_max_age_s: float = 1.0  # |now - header stamp| beyond this: rejected as stale
    device_silent_s: float = 0.5    # no valid reply this long while connected: ERROR
    device: int | None = None       # Pololu protocol device number; None = compact
    crc: bool = False
    multiple_targets: bool = True
    require_estop_lock: bool = False   # refuse activation until an estop_lock is heard


@dataclass
class DriverCounters:
    frames_sent: int = 0
    write_errors: int = 0
    clamps: int = 0
    rejected_commands: int = 0
    stale_commands: int = 0
    unknown_phase_commands: int = 0   # applied; the phase is a label the driver does not use
    ignored_commands: int = 0
    coalesced_commands: int = 0
    watchdog_trips: int = 0
    estops: int = 0
    estop_requests: int = 0   # every e-stop asked for, latched already or not
    disconnects: int = 0
    replies: int = 0
    reply_timeouts: int = 0
    invalid_replies: int = 0


class DriverCore:
    """Owns the driver's state; the port owner calls output() and feeds replies back."""

    def __init__(self, calibration: Calibration, config: DriverConfig = DriverConfig()) -> None:
        self.calibration = calibration
        self.config = config
        self.multiple_targets = config.multiple_targets and calibration.contiguous()
        self.counters = DriverCounters()
        frames = [Frame(Command.GET_POSITION, c, (), config.device) for c in calibration.channels]
        frames.append(Frame(Command.GET_ERRORS, 0, (), config.device))
        self._feedback_query = (b''.join(encode(f, config.crc) for f in frames),
                                FEEDBACK_REPLY_LENGTH)
        self.latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.active = False
        self.estopped = False
        self.estop_reason = ''
        self.tripped = False
        self.connected = False
        self.maestro_errors = 0     # bits seen since the last diagnostics read
        self._last_command: float | None = None
        self._lock_seen: float | None = None
        self._lock_true = False
        self._desired: tuple[int, ...] | None = None   # None: nothing to say to the servos yet
        self._written: tuple[int, ...] | None = None
        self._setup_pending = False
        self._off_at: float | None = None
        # (targets, stamp age at arrival or None, arrival time) of commands not yet written
        self._queue: deque[tuple[tuple[int, ...], float | None, float]] = deque()
        self._connected_at = 0.0
        self._last_reply: float | None = None
        self._last_invalid: float | None = None

    # State.
    @property
    def state(self) -> DriverState:
        if not self.connected:
            return DriverState.DISCONNECTED
        if self.estopped:
            return DriverState.ESTOPPED
        if not self.active:
            return DriverState.INACTIVE
        return DriverState.SAFE_POSE if self.tripped else DriverState.ACTIVE

    @property
    def desired_targets(self) -> tuple[int, ...] | None:
        """What the servos should get now (quarter-us, JOINTS order; zeros = pulses off)."""
        return self._desired

    @property
    def parked(self) -> bool:
        """True once pulses-off has been handed to the port after a park."""
        return self._off_at is None and self._written == PULSES_OFF

    # Link events.
    def connected_at(self, now: float) -> None:
        """Note that the port is open: resend setup and the current allowed target."""
        self.connected = True
        self._written = None
        self._setup_pending = True
        self._connected_at = now
        self._last_reply = None

    def link_lost(self) -> None:
        if self.connected:
            self.counters.disconnects += 1
        self.connected = False
        self._written = None

    @property
    def waiting_for_lock(self) -> bool:
        """True while require_estop_lock holds activation back: no estop_lock heard yet."""
        return self.config.require_estop_lock and self._lock_seen is None

    # Lifecycle events.
    def activate(self) -> str:
        """Start taking commands; return why not ('' once active)."""
        if self.waiting_for_lock:
            return ('require_estop_lock is true and no estop_lock has been heard: start '
                    '`flipperctl deadman` for this robot')
        self.active = True
        self.tripped = False
        self._last_command = None   # the watchdog arms at the first command
        self._off_at = None
        return ''

    def park(self, now: float) -> float:
        """Deactivate: safe pose now, pulses off park_s later; return that time."""
        self.active = False
        self._last_command = None
        self._queue.clear()
        if not self.estopped:
            self._desired = self._safe_targets()
            self._off_at = now + self.config.park_s
        else:
            self._off_at = None
        return now + self.config.park_s

    def pulses_off(self) -> None:
        """Stop every pulse at once (error, e-stop)."""
        self._desired = PULSES_OFF
        self._off_at = None
        self._queue.clear()

    def use_calibration(self, calibration: Calibration) -> None:
        """Drive by another calibration from the next output on (flipper_calibrate's window)."""
        self.calibration = calibration

    # Commands and safety events.
    def command(self, values: tuple[float, float, float, float], now: float,
                stamp_age_s: float | None = None) -> tuple[CommandOutcome, list[str]]:
        """Take (left spread, left swing, right spread, right swing), spreads total (rad).

        stamp_age_s: driver clock minus the header stamp (s), None for an unstamped message.
        Return the outcome and the names of the joints clamped to the calibrated range.
        """
        if not self.active or self.estopped:
            self.counters.ignored_commands += 1
            return CommandOutcome.IGNORED, []
        if not all(math.isfinite(v) for v in values):
            self.counters.rejected_commands += 1
            return CommandOutcome.REJECTED, []
        if stamp_age_s is not None and abs(stamp_age_s) > self.config.command_max_age_s:
            self.counters.stale_commands += 1
            return CommandOutcome.STALE, []
        targets, clamped = self.targets(joint_angles(*values))
        self._desired = tuple(targets)
        self._last_command = now
        self.tripped = False
        self._off_at = None
        if len(self._queue) >= MAX_QUEUED_COMMANDS:
            self._queue.popleft()
            self.counters.coalesced_commands += 1
        self._queue.append((self._desired, stamp_age_s, now))
        return CommandOutcome.ACCEPTED, clamped

    def estop(self, why: str) -> bool:
        """Latch the e-stop (pulses off); return False if it was already latched."""
        self.pulses_off()
        self.counters.estop_requests += 1
        if self.estopped:
            return False
        self.estopped, self.estop_reason = True, why
        self.counters.estops += 1
        return True

    def reset_estop(self, now: float) -> tuple[bool, str]:
        if self._lock_blocks(now):
            return False, 'estop_lock is silent or true: cannot reset'
        self.estopped, self.estop_reason = False, ''
        self._last_command = None   # pulses stay off until the next command
        self.tripped = False
        return True, 'e-stop reset: commands accepted again'

    def lock(self, value: bool, now: float) -> bool:
        """Take an estop_lock message (True = stop); return True if it engaged the e-stop."""
        self._lock_true = value
        self._lock_seen = now
        return self.estop('estop_lock true') if value else False

    def step(self, now: float) -> list[str]:
        """Apply the time rules; return what happened, for the log."""
        events = []
        if not self.estopped and self._lock_blocks(now):
            self.estop('estop_lock went silent')
            events.append('E-STOP engaged (estop_lock went silent): no pulses until reset_estop')
        if (self.active and not self.estopped and not self.tripped
                and self._last_command is not None
                and now - self._last_command > self.config.command_timeout_s):
            self.tripped = True
            self.counters.watchdog_trips += 1
            self._desired = self._safe_targets()
            self._queue.clear()
            events.append('no flipper/command within command_timeout_s: safe pose')
        if self._off_at is not None and now >= self._off_at:
            self.pulses_off()
        return events

    def next_rule_at(self) -> float:
        """When a time rule of step() may next act (clock s; inf if none can)."""
        due = math.inf
        if not self.estopped and self._lock_seen is not None and not self._lock_true:
            due = self._lock_seen + self.config.estop_lock_timeout_s
        if (self.active and not self.estopped and not self.tripped
                and self._last_command is not None):
            due = min(due, self._last_command + self.config.command_timeout_s)
        return due if self._off_at is None else min(due, self._off_at)

    def output(self, now: float) -> bytes:
        """Bytes to write now: setup after a connect, each queued command, the target."""
        if not self.connected:
            self._queue.clear()   # the target the rules allow is sent on reconnect
            return b''
        data = b''
        if self._setup_pending:
            data, self._setup_pending = self.setup_bytes(), False
        while self._queue:
            targets, stamp_age_s, arrived = self._queue.popleft()
            data += self._frame(targets)
            if stamp_age_s is not None:   # header stamp -> frame handed to the port
                self.latencies_ms.append((stamp_age_s + now - arrived) * 1e3)
        if self._desired is not None and self._desired != self._written:
            data += self._frame(self._desired)
        return data

    def _frame(self, targets: tuple[int, ...]) -> bytes:
        self._written = targets
        self.counters.frames_sent += 1
        return self.target_bytes(list(targets))

    # Feedback.
    def feedback_query(self) -> tuple[bytes, int]:
        """Get Position of every joint and Get Errors, back to back; expected reply length."""
        return self._feedback_query

    def feedback_reply(self, reply: bytes, now: float) -> dict[str, float] | None:
        """Validate a feedback reply; return joint angles (NaN = no pulses) or None."""
        size = REPLY_LENGTH[Command.GET_POSITION]
        if len(reply) != FEEDBACK_REPLY_LENGTH:
            self.invalid_reply(now)
            return None
        positions = [decode_u16(reply[i * size:(i + 1) * size]) for i in range(len(JOINTS))]
        errors = decode_u16(reply[len(JOINTS) * size:])
        if errors & ~VALID_ERROR_BITS or not all(
                self._plausible(name, p) for name, p in zip(JOINTS, positions)):
            self.invalid_reply(now)
            return None
        self.counters.replies += 1
        self._last_reply = now
        self.maestro_errors |= errors
        return {name: (self.calibration.joints[name].to_angle(p) if p else math.nan)
                for name, p in zip(JOINTS, positions)}

    def reply_timeout(self) -> None:
        self.counters.reply_timeouts += 1

    def invalid_reply(self, now: float) -> None:
        self.counters.invalid_replies += 1
        self._last_invalid = now

    def health(self, now: float) -> tuple[Health, str]:
        silent_for = now - (self._last_reply if self._last_reply is not None
                            else self._connected_at)
        if not self.connected:
            return Health.ERROR, 'disconnected, reconnecting'
        if self.estopped:
            return Health.ERROR, f'e-stop latched ({self.estop_reason})'
        garbling = self._last_invalid is not None and \
            now - self._last_invalid <= self.config.device_silent_s
        if silent_for > self.config.device_silent_s:
            what = 'only invalid replies from the device' if garbling else \
                'device not answering'
            return Health.ERROR, f'{what} for {silent_for:.1f} s'
        if garbling:
            return Health.WARN, 'invalid replies from the device'
        if self.tripped:
            return Health.WARN, 'command timeout: safe pose'
        if self.maestro_errors:
            return Health.WARN, 'Maestro error register set'
        if not self.active and self.waiting_for_lock:
            return Health.WARN, 'inactive: waiting for an estop_lock (flipperctl deadman)'
        return Health.OK, self.state.value

    # Conversions.
    def targets(self, angles: dict[str, float]) -> tuple[list[int], list[str]]:
        """Quarter-us targets in JOINTS order and the names of the joints that were clamped."""
        targets, clamped = [], []
        for name in JOINTS:
            joint = self.calibration.joints[name]
            angle, was_clamped = joint.clamp(angles[name])
            if was_clamped:
                clamped.append(name)
            targets.append(joint.to_target(angle))
        self.counters.clamps += len(clamped)
        return targets, clamped

    def target_bytes(self, targets: list[int]) -> bytes:
        """One Set Multiple Targets frame, or one Set Target per channel (Micro Maestro)."""
        channels, device = self.calibration.channels, self.config.device
        if self.multiple_targets:
            return encode(set_multiple_targets(channels[0], targets, device), self.config.crc)
        return b''.join(encode(Frame(Command.SET_TARGET, c, (t,), device), self.config.crc)
                        for c, t in zip(channels, targets))

    def setup_bytes(self) -> bytes:
        """Speed and acceleration for every channel (sent after each (re)connect)."""
        frames = []
        for joint in self.calibration.joints.values():
            frames.append(Frame(Command.SET_SPEED, joint.channel, (joint.speed,),
                                self.config.device))
            frames.append(Frame(Command.SET_ACCELERATION, joint.channel, (joint.acceleration,),
                                self.config.device))
        return b''.join(encode(f, self.config.crc) for f in frames)

    def _safe_targets(self) -> tuple[int, ...]:
        """Flippers closed, swing neutral: each joint's calibrated neutral."""
        return tuple(self.targets({name: self.calibration.joints[name].neutral_rad
                                   for name in JOINTS})[0])

    def _plausible(self, name: str, position: int) -> bool:
        joint = self.calibration.joints[name]
        low, high = sorted((joint.pulse_min_us * 4, joint.pulse_max_us * 4))
        return position == 0 or low - REPLY_MARGIN_QUS <= position <= high + REPLY_MARGIN_QUS

    def lock_state(self, now: float) -> str:
        """Say the estop_lock as the driver sees it: none (never heard), released, true, silent."""
        if self._lock_seen is None:
            return 'none'
        if self._lock_true:
            return 'true'
        return 'silent' if now - self._lock_seen > self.config.estop_lock_timeout_s else 'released'

    def _lock_blocks(self, now: float) -> bool:
        """Tell whether a seen estop_lock publisher is true now or silent beyond its timeout."""
        return self._lock_seen is not None and (
            self._lock_true or now - self._lock_seen > self.config.estop_lock_timeout_s)


def joint_angles(left_spread: float, left_swing: float, right_spread: float,
                 right_swing: float) -> dict[str, float]:
    """Total spreads (rad, 0..pi) -> servo angles (model/kinematics.py's inverse)."""
    return {'left_spread_servo': float(servo_of_spread(left_spread)), 'left_swing': left_swing,
            'right_spread_servo': float(servo_of_spread(right_spread)),
            'right_swing': right_swing}
