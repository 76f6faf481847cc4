"""The push / glide / recover state machine (section 6 of the paper), clock passed in.

PUSH: spread opens at once to the push spread, the swing runs from -A/2 to +A/2 at
push_velocity. GLIDE: the swing holds, the spread closes at once to closed_spread.
RECOVER: spread stays closed, the swing returns to -A/2 at recover_velocity. Then the next
stroke. A stop finishes a PUSH first (the safe point), then parks: spread 0, swing 0; a
push with more than MAX_STOP_DELAY_S left is cut short, so a stop always ends within it.
"""

from dataclasses import dataclass

from flipper_control.gait.errors import GaitError
from flipper_control.gait.params import Gait, MODE_HOLD, MODE_STOP
from flipper_control.phases import Phase, SWIMMING


@dataclass(frozen=True)
class SideCommand:
    spread: float          # rad, total spread
    swing: float           # rad
    swing_velocity: float  # rad/s


@dataclass(frozen=True)
class GaitOutput:
    phase: int
    stroke: int
    left: SideCommand
    right: SideCommand
    phase_elapsed: float
    phase_duration: float
    phase_changed: bool


PARKED = SideCommand(0.0, 0.0, 0.0)
MAX_STOP_DELAY_S = 1.0
ESTOPPED_REFUSAL = 'e-stop engaged: reset_estop, then start or send a goal again'


class GaitMachine:
    """Feed it gaits and times; it returns what both flippers should do now."""

    def __init__(self) -> None:
        self.gait = Gait()
        self.phase = Phase.IDLE
        self.stroke = 0
        self.strokes_done = 0
        self.strokes_target = 0          # 0 = until stopped
        self._pending: Gait | None = None
        self._phase_start = 0.0
        self._stop_deadline: float | None = None
        self._changed = True
        self.estopped = False   # the driver's e-stop latch, as heard on estop_state

    @property
    def swimming(self) -> bool:
        return self.phase in SWIMMING

    def check_allowed(self, gait: Gait) -> None:
        """Raise GaitError for a gait that would move the robot while e-stopped."""
        if self.estopped and gait.mode != MODE_STOP:
            raise GaitError(ESTOPPED_REFUSAL)

    def set_gait(self, gait: Gait, now: float, strokes: int | None = None) -> None:
        """Apply a validated gait: SWIM starts (or changes at the next stroke), STOP parks.

        strokes bounds the swim from now (0 = until stopped); None steers a running swim
        and keeps its bound and count (a Swim goal's count holds whatever steers it).
        GaitError while e-stopped, for anything but a stop.
        """
        self.check_allowed(gait)
        if gait.mode == MODE_STOP:
            self.request_stop(now)
            self.gait = gait if not self.swimming else self.gait
            return
        self._stop_deadline = None
        steering = strokes is None and self.swimming
        if not steering:
            self.strokes_target, self.strokes_done = strokes or 0, 0
        if gait.mode == MODE_HOLD:
            self.gait = gait
            self._enter(Phase.HOLD, now)
        elif self.swimming:
            self._pending = gait     # never change a stroke half way
        else:
            self.gait, self.stroke = gait, 1
            self._enter(Phase.PUSH, now)

    def request_stop(self, now: float) -> None:
        """Park at the end of the current push (at most MAX_STOP_DELAY_S away) or at once."""
        if self.phase == Phase.HOLD:
            self._park()
        elif self.swimming and self._stop_deadline is None:
            self._stop_deadline = now + MAX_STOP_DELAY_S

    def estop(self) -> None:
        """E-stop: IDLE at once, forgetting any pending gait and stroke target; latched.

        The driver has already cut the pulses, so there is no safe point to wait for. Until
        reset_estop every gait but a stop is refused.
        """
        self.estopped = True
        self._pending, self.strokes_target = None, 0
        if self.phase != Phase.IDLE:
            self._park()

    def reset_estop(self) -> None:
        """Unlatch; stay idle until a new gait is set (ISO 13850: a reset never restarts)."""
        self.estopped = False

    def _enter(self, phase: int, now: float) -> None:
        self.phase, self._phase_start, self._changed = phase, now, True

    def _park(self) -> None:
        self.phase, self._changed, self._stop_deadline = Phase.IDLE, True, None

    def _duration(self) -> float:
        if not self.swimming:    # a HOLD gait's rates are unused and may be 0
            return 0.0
        return self.gait.durations[self.phase - Phase.PUSH]

    def _advance(self, now: float) -> None:
        """Leave the phase whose time is up, keeping the schedule while steps come on time.

        A late step never skips a phase: one whose whole duration has already passed when
        it is entered starts now instead (the stroke runs late), so every phase's commands
        and state go out, and a clock jump resynchronises. Zero-length phases pass at once.
        """
        for _ in range(len(SWIMMING) + 1):
            if not self.swimming or now - self._phase_start < self._duration():
                break
            end = self._phase_start + self._duration()
            if self.phase == Phase.PUSH:
                if self._stop_deadline is not None:
                    self._park()
                    return
                self._enter(Phase.GLIDE, end)
            elif self.phase == Phase.GLIDE:
                self._enter(Phase.RECOVER, end)
            else:
                self._finish_stroke(end)
            if self.swimming and 0.0 < self._duration() <= now - self._phase_start:
                self._phase_start = now
        if self._stop_deadline is not None and (self.phase in (Phase.GLIDE, Phase.RECOVER)
                                                or now >= self._stop_deadline):
            self._park()

    def _finish_stroke(self, end: float) -> None:
        self.strokes_done += 1
        if self.strokes_target and self.strokes_done >= self.strokes_target:
            self._park()
            return
        if self._pending is not None:
            self.gait, self._pending = self._pending, None
        self.stroke += 1
        self._enter(Phase.PUSH, end)

    def step(self, now: float) -> GaitOutput:
        """Return the command for time now (s, the node clock)."""
        self._advance(now)
        elapsed = max(now - self._phase_start, 0.0)
        left, right = self._sides(elapsed)
        changed, self._changed = self._changed, False
        return GaitOutput(self.phase, self.stroke, left, right, elapsed if self.phase else 0.0,
                          self._duration(), changed)

    def _sides(self, elapsed: float) -> tuple[SideCommand, SideCommand]:
        gait, half = self.gait, self.gait.swing_amplitude / 2
        if self.phase == Phase.PUSH:
            swing = min(-half + gait.push_velocity * elapsed, half)
            return (SideCommand(gait.left_spread, swing, gait.push_velocity),
                    SideCommand(gait.right_spread, swing, gait.push_velocity))
        if self.phase == Phase.GLIDE:
            side = SideCommand(gait.closed_spread, half, 0.0)
            return side, side
        if self.phase == Phase.RECOVER:
            swing = max(half - gait.recover_velocity * elapsed, -half)
            side = SideCommand(gait.closed_spread, swing, -gait.recover_velocity)
            return side, side
        if self.phase == Phase.HOLD:
            return (SideCommand(gait.left_spread, gait.swing_amplitude, 0.0),
                    SideCommand(gait.right_spread, gait.swing_amplitude, 0.0))
        return PARKED, PARKED

