"""flipper_bag: look inside MCAP bags (info, export to CSV, plots)."""

import argparse
from collections import defaultdict
import csv
from pathlib import Path
import sys

import numpy as np

from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import BagReader, ros_messages
from flipper_control.tools.estimate_rows import estimate_row, plot_estimates

GAP_FACTOR = 5.0   # a gap is an interval over 5x the topic's median period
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
        times = np.sort(np.array(stamps[topic])) / 1e9
        intervals = np.diff(times)
        rate = 1.0 / np.median(intervals) if len(intervals) and np.median(intervals) > 0 else 0
        gaps = int(np.sum(intervals > GAP_FACTOR * np.median(intervals))) if len(
            intervals) else 0
        print(f'  {topic:<28} {types[topic]:<44} {len(times):>7} {rate:>9.1f} {gaps:>5}')
    _say_damage(reader)
    return 0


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
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            return info(args.bag)
        if args.command == 'export':
            return export(args.bag, args.topic, args.csv)
        return plot(args.bag, args.out)
    except BagError as error:
        print(f'flipper_bag: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
