"""flipper_bag: look inside MCAP bags (info, CSV export, plots, a Foxglove copy, reindex)."""

import argparse
from collections import defaultdict
import csv
from pathlib import Path
import sys

import foxglove
from foxglove.channels import FrameTransformsChannel
import numpy as np

from flipper_control.bag.definitions import full_definition
from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import BagReader, message_class, ros_messages
from flipper_control.bag.reindex import reindex
from flipper_control.robot.description import BASE_FRAME, urdf_file
from flipper_control.tools.estimate_rows import estimate_row, plot_estimates
from flipper_control.viewer.scene import joint_positions, RobotScene, SCENE_TOPIC

GAP_FACTOR = 5.0   # a gap is an interval over 5x the topic's mean period
BURST_FRACTION = 0.1   # arrivals closer than this share of the mean period: one burst
PROGRESS_EVERY = 20000


def _progress(count: int) -> None:
    if count % PROGRESS_EVERY == 0:
        print(f'\r  {count} messages read', end='', file=sys.stderr, flush=True)


def info(path: str) -> int:
    reader = BagReader(path)
    stamps: dict[str, list[int]] = defaultdict(list)
    types: dict[str, str] = {}
    for count, message in enumerate(reader.messages(), 1):
        stamps[message.topic].append(message.log_time_ns)
        types[message.topic] = message.type_name
        _progress(count)
    everything = [t for times in stamps.values() for t in times]
    duration = (max(everything) - min(everything)) / 1e9 if everything else 0.0
    print(f'bag: {path} ({len(reader.files)} file(s))')
    print(f'duration: {duration:.3f} s, messages: {len(everything)}')
    print(f'  {"topic":<28} {"type":<44} {"count":>7} {"rate (Hz)":>9} {"gaps":>5}')
    for topic in sorted(stamps):
        rate, gaps = rate_and_gaps(np.array(stamps[topic]) / 1e9)
        print(f'  {topic:<28} {types[topic]:<44} {len(stamps[topic]):>7} {rate:>9.1f} {gaps:>5}')
    _say_damage(reader)
    return 0


def rate_and_gaps(times_s: np.ndarray) -> tuple[float, int]:
    """Return a topic's mean rate (Hz) and its gaps: intervals over GAP_FACTOR mean periods.

    The mean, not the median: log times are arrivals, and a node that takes its inputs on a
    timer (the estimator, every 0.1 s) publishes in bursts, whose median interval is
    microseconds (a 70 Hz topic showed 2700 Hz and a gap every burst). So gaps are counted
    between bursts, against the bursts' own mean period: arrivals closer than
    BURST_FRACTION of the mean period are one burst (a steady topic is a burst a message).
    """
    times = np.sort(times_s)
    span = times[-1] - times[0] if len(times) > 1 else 0.0
    if span <= 0:
        return 0.0, 0
    period = span / (len(times) - 1)
    starts = times[np.r_[True, np.diff(times) > BURST_FRACTION * period]]
    burst_period = span / (len(starts) - 1) if len(starts) > 1 else span
    return 1.0 / period, int(np.sum(np.diff(starts) > GAP_FACTOR * burst_period))


def _say_damage(reader: BagReader) -> None:
    """Say what a damaged bag lost (on stderr for export and plot, whose stdout is data)."""
    for recovery in reader.report.recovered:
        print(f'damaged: {recovery.describe()}', file=sys.stderr)


def _flatten(message, prefix: str = '') -> dict:
    row = {}
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        if hasattr(value, 'get_fields_and_field_types'):
            row.update(_flatten(value, f'{prefix}{name}.'))
        elif isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
            for index, item in enumerate(list(value)):
                row[f'{prefix}{name}[{index}]'] = item
        else:
            row[f'{prefix}{name}'] = value
    return row


def export(path: str, topic: str, out: str) -> int:
    reader = BagReader(path)
    rows = []
    for count, (message, decoded) in enumerate(ros_messages(reader, {topic}), 1):
        rows.append({'log_time_ns': message.log_time_ns, **_flatten(decoded)})
        _progress(count)
    _say_damage(reader)
    if reader.report.unknown_types:
        raise BagError(f'{topic}: type(s) {sorted(reader.report.unknown_types)} not installed')
    if not rows:
        raise BagError(f'{path}: no messages on {topic}')
    with Path(out).open('w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f'wrote {len(rows)} rows of {topic} to {out}')
    return 0


def plot(path: str, out: str) -> int:
    wanted = {'/flipper/estimate', '/flipper/gait_state'}
    estimates, phases, start = [], [], None
    reader = BagReader(path)
    for message, decoded in ros_messages(reader, wanted):
        start = message.log_time_ns if start is None else start
        t = (message.log_time_ns - start) / 1e9
        if message.topic == '/flipper/gait_state':
            phases.append((t, decoded.phase))
        else:
            estimates.append(estimate_row(t, decoded))
    _say_damage(reader)
    if not estimates:
        raise BagError(f'{path}: no /flipper/estimate messages to plot')
    figure = plot_estimates(Path(out), estimates, phases, f'bag {Path(path).name}', 'bag.png')
    print(f'wrote {figure}')
    return 0


def _scene_topics(topics: dict[str, str]) -> dict[str, str]:
    """Each recorded joint_states or mock/odometry topic -> its robot's transforms topic."""
    found = {}
    for topic, type_name in topics.items():
        for suffix, wanted in (('joint_states', 'sensor_msgs/msg/JointState'),
                               ('mock/odometry', 'nav_msgs/msg/Odometry')):
            robot = topic[:-len(suffix)]
            if topic.endswith(suffix) and type_name == wanted and not robot.endswith('mock/'):
                found[topic] = f'{robot}{SCENE_TOPIC}/transforms'
    return found


def _ros2_channel(context, topic: str, type_name: str):
    return foxglove.Channel(topic, message_encoding='cdr', context=context, schema=foxglove.Schema(
        name=type_name, encoding='ros2msg', data=full_definition(type_name).encode()))


class _Transforms:
    """The transforms of joint_states and odometry messages, frames prefixed as recorded."""

    def __init__(self, urdf: str) -> None:
        self.urdf = urdf
        self.scenes: dict[str, RobotScene] = {}

    def _scene(self, base_frame: str) -> RobotScene:
        prefix = base_frame[:-len(BASE_FRAME)] if base_frame.endswith(BASE_FRAME) else ''
        if prefix not in self.scenes:
            self.scenes[prefix] = RobotScene(self.urdf, lambda frame: prefix + frame)
        return self.scenes[prefix]

    def of(self, decoded, stamp_ns: int):
        if hasattr(decoded, 'child_frame_id'):   # nav_msgs/Odometry: odom -> base_link
            return self._scene(decoded.child_frame_id).body_transform(
                decoded.header.frame_id, decoded.pose.pose, stamp_ns)
        return self._scene(decoded.header.frame_id).transforms(joint_positions(decoded),
                                                                stamp_ns)


def foxglove_copy(path: str, out: str) -> int:
    """Copy a bag into one MCAP for Foxglove, adding the toe and body transforms it lacks.

    A bag with /tf has its transforms already. For one recorded before state_publisher
    (no /tf), they are computed here from joint_states (and the mock's odometry) with the
    URDF's kinematics, as Foxglove FrameTransforms; robot_description is added if missing.
    """
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import String

    if Path(out).exists():
        raise BagError(f'{out} exists: give another --out (nothing is overwritten)')
    reader = BagReader(path)
    topics = reader.topics()
    urdf = urdf_file().read_text()
    sources = {} if '/tf' in topics else {   # a bag from before /tf: computed here
        source: target for source, target in _scene_topics(topics).items()
        if target not in topics}
    if not Path(out).parent.is_dir():
        raise BagError(f'{out}: folder {Path(out).parent} does not exist')
    context, transforms = foxglove.Context(), _Transforms(urdf)
    channels = {topic: _ros2_channel(context, topic, kind) for topic, kind in topics.items()}
    targets = {target: FrameTransformsChannel(target, context=context)
               for target in set(sources.values())}
    added = count = 0
    with foxglove.open_mcap(out, context=context):
        for count, message in enumerate(reader.messages(), 1):
            if count == 1 and sources and '/robot_description' not in topics:
                _ros2_channel(context, '/robot_description', 'std_msgs/msg/String').log(
                    serialize_message(String(data=urdf)), log_time=message.log_time_ns)
            channels[message.topic].log(message.data, log_time=message.log_time_ns)
            if message.topic in sources:
                decoded = deserialize_message(message.data, message_class(message.type_name))
                targets[sources[message.topic]].log(
                    transforms.of(decoded, message.log_time_ns), log_time=message.log_time_ns)
                added += 1
            _progress(count)
    _say_damage(reader)
    print(f'wrote {out}: {count} messages copied, {added} transforms added on '
          f'{", ".join(sorted(targets)) or "no topic (the bag has them, or no joint_states)"}')
    return 0


def reindex_bag(path: str) -> int:
    report = reindex(path)
    for recovery in report.recovered:
        print(f'damaged: {recovery.describe()}', file=sys.stderr)
    for topic, why in report.skipped.items():
        print(f'skipped {topic}: {why} (kept in {report.original})', file=sys.stderr)
    print(f'reindexed {path}: {report.messages} messages in files with summaries and a '
          f'metadata.yaml; the bag as it was: {report.original}')
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='flipper_bag', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('info', help='topics, types, counts, rates, duration, gaps').add_argument(
        'bag')
    ex = sub.add_parser('export', help='one topic to CSV (every field a column)')
    ex.add_argument('bag')
    ex.add_argument('--topic', required=True)
    ex.add_argument('--csv', required=True)
    pl = sub.add_parser('plot', help='spread, area, thrust/drag, servo angles; phases shaded')
    pl.add_argument('bag')
    pl.add_argument('--out', required=True)
    fg = sub.add_parser('foxglove', help='one MCAP for Foxglove: every message, plus the toe '
                        'and body transforms (and robot_description) the bag lacks')
    fg.add_argument('bag')
    fg.add_argument('--out', required=True, help='the new .mcap file')
    sub.add_parser('reindex', help='make a bag cut by a crash or a full disk readable by '
                   'every reader (summaries, metadata.yaml); the original is kept as '
                   '<bag>.damaged').add_argument('bag')
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            return info(args.bag)
        if args.command == 'export':
            return export(args.bag, args.topic, args.csv)
        if args.command == 'foxglove':
            return foxglove_copy(args.bag, args.out)
        if args.command == 'reindex':
            return reindex_bag(args.bag)
        return plot(args.bag, args.out)
    except BagError as error:
        print(f'flipper_bag: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
