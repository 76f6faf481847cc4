"""The mock swim demo driven by bringup --demo: forward, turn, stop; summary and plots."""

import csv
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from flipper_control.hardware.calibration import JOINTS
from flipper_control.namespace import driver_status
from flipper_control.tools.bringup import foxglove_address
from flipper_control.tools.estimate_rows import ESTIMATE_COLUMNS, estimate_row, plot_estimates
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperEstimate, GaitParams, GaitState
from flipper_interfaces_msgs.srv import SetGait

SCRIPT = (('forward_85', 3), ('turn_left_85', 2))
PARK_TOLERANCE_RAD = 0.03


class Stopped(Exception):
    """The operator pressed Ctrl-C, or a child died."""


class DemoError(Exception):
    """The demo cannot go on (a wait timed out, a goal was rejected); one line says why."""


class DemoClient:
    def __init__(self, stop: dict, supervisor, namespace: str) -> None:
        self.stop, self.supervisor, self.namespace = stop, supervisor, namespace
        self.node = rclpy.create_node('flipper_demo', namespace=namespace or '/')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.t0 = time.monotonic()
        self.estimates: list[tuple] = []
        self.phases: list[tuple[float, int]] = []
        self.diagnostics: dict[str, str] = {}
        self.mock: dict[str, float] = {}
        self.node.create_subscription(FlipperEstimate, 'flipper/estimate', self._on_estimate, 50)
        self.node.create_subscription(GaitState, 'flipper/gait_state', self._on_state, 50)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.node.create_subscription(JointState, 'mock/joint_states', self._on_mock, 10)
        self.swim = ActionClient(self.node, Swim, 'flipper/swim')
        self.set_gait = self.node.create_client(SetGait, 'flipper/set_gait')

    def _on_estimate(self, m: FlipperEstimate) -> None:
        self.estimates.append(estimate_row(time.monotonic() - self.t0, m))

    def _on_state(self, m: GaitState) -> None:
        self.phases.append((time.monotonic() - self.t0, m.phase))

    def _on_diag(self, m: DiagnosticArray) -> None:
        status = driver_status(m, self.namespace)
        if status is not None:
            self.diagnostics = {kv.key: kv.value for kv in status.values}

    def _on_mock(self, m: JointState) -> None:
        self.mock = dict(zip(m.name, m.position))

    def spin_until(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if self.stop['requested'] or self.supervisor.failure():
                raise Stopped(what)
            if time.monotonic() > deadline:
                raise DemoError(f'timed out after {timeout:g} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def swim_preset(self, preset: str, strokes: int) -> Swim.Result:
        goal = Swim.Goal(params=GaitParams(mode=GaitParams.MODE_SWIM, preset=preset),
                         strokes=strokes)
        progress = {'stroke': 0}

        def feedback(message) -> None:
            if message.feedback.stroke != progress['stroke']:
                progress['stroke'] = message.feedback.stroke
                print(f'demo: {preset}: stroke {message.feedback.stroke}/{strokes}, predicted '
                      f'{message.feedback.predicted_distance * 100:.1f} cm', flush=True)

        sent = self.swim.send_goal_async(goal, feedback_callback=feedback)
        self.spin_until(sent.done, 10.0, f'{preset} goal acceptance')
        handle = sent.result()
        if not handle.accepted:
            raise DemoError(f'swim goal {preset} rejected')
        result = handle.get_result_async()
        self.spin_until(result.done, 10.0 + 5.0 * strokes, f'{preset} result')
        return result.result().result


def _summary(client: DemoClient, results: list, parked: bool) -> str:
    data = np.array([e for e in client.estimates if e[1] == FlipperEstimate.SOURCE_COMMANDED])
    diag = client.diagnostics
    area_cm2 = data[:, 4] * 1e4 if len(data) else np.zeros(1)
    rows = [
        ('strokes', f'{sum(r.strokes_completed for r in results)}'),
        ('mean / peak area (both flippers)', f'{area_cm2.mean():.1f} / {area_cm2.max():.1f} cm^2'),
        ('peak thrust / peak drag', f'{data[:, 5].max():.3f} / {data[:, 6].max():.3f} N'
         if len(data) else 'n/a'),
        ('predicted distance', f'{sum(r.predicted_distance for r in results) * 100:.1f} cm'),
        ('command latency p50 / p99 (stamp -> frame written)',
         f'{diag.get("command_latency_p50_ms", "n/a")} / '
         f'{diag.get("command_latency_p99_ms", "n/a")} ms'),
        ('e-stops / watchdog trips', f'{diag.get("estops", "n/a")} / '
         f'{diag.get("watchdog_trips", "n/a")}'),
        ('servos parked at the end (mock)', 'yes' if parked else 'NO'),
    ]
    width = max(len(r[0]) for r in rows)
    return '\n'.join(f'  {name:<{width}}  {value}' for name, value in rows)


def _write_outputs(run_dir: Path, client: DemoClient) -> list[Path]:
    with (run_dir / 'estimates.csv').open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(ESTIMATE_COLUMNS)
        writer.writerows(client.estimates)
    return [plot_estimates(run_dir, client.estimates, client.phases,
                           'flipper_control mock swim demo', 'demo.png')]


def run_demo(run_dir: Path, stop: dict, supervisor, namespace: str = '') -> int:
    """Drive the demo; return the exit code for bringup."""
    client = DemoClient(stop, supervisor, namespace)   # rclpy is bringup's (init, shutdown)
    try:
        client.spin_until(lambda: client.diagnostics.get('active') == 'True', 45.0,
                          'servo_driver to become active')
        client.spin_until(lambda: client.swim.server_is_ready(), 30.0, 'the flipper/swim action')
        client.spin_until(lambda: client.estimates, 30.0, 'the estimator')
        if any(child.name == 'foxglove_server' for child in supervisor.members):
            client.spin_until(lambda: foxglove_address(run_dir), 30.0, 'the Foxglove server')
            print(f'demo: watch it live in Foxglove at {foxglove_address(run_dir)} (layout: '
                  'foxglove/flipper_layout.json)', flush=True)
        results = [client.swim_preset(preset, strokes) for preset, strokes in SCRIPT]
        future = client.set_gait.call_async(SetGait.Request(params=GaitParams(
            mode=GaitParams.MODE_STOP)))
        client.spin_until(future.done, 5.0, 'stop')
        client.spin_until(lambda: client.phases and client.phases[-1][1] == 0, 5.0, 'idle')
        client.spin_until(lambda: all(abs(client.mock.get(n, 1.0)) < PARK_TOLERANCE_RAD
                                      for n in JOINTS), 5.0, 'parked servos')
        end = time.monotonic() + 1.1   # one more diagnostics message with the final counters
        client.spin_until(lambda: time.monotonic() > end, 2.0, 'final diagnostics')
        run_dir.mkdir(parents=True, exist_ok=True)
        plots = _write_outputs(run_dir, client)
        print('demo: summary\n' + _summary(client, results, parked=True), flush=True)
        print(f'demo: run folder {run_dir.resolve()} (estimates.csv, '
              f'{", ".join(p.name for p in plots)}, logs/)', flush=True)
        return 0
    except Stopped as why:
        print(f'demo: stopped while waiting for {why}', flush=True)
        return 130 if stop['requested'] else 1
    except DemoError as error:
        print(f'demo: error: {error}; see {run_dir / "logs"}', flush=True)
        return 1
    finally:
        client.node.destroy_node()



