"""Wake-ups and CPU per thread of running processes: where a node's CPU goes.

Run (beside a swim, e.g. `python bench/cpu_budget.py --seconds 40 --baseline ''`):
    python bench/thread_wakeups.py servo_driver mock_hardware [--seconds 5]
Each name is matched against the processes' command lines (pgrep -f). Per thread: its name
(`python` for every Python thread; Fast DDS names its own dds.*), the times it slept and was
woken (voluntary context switches: a wait for the GIL counts too), and its CPU in % of one
core (user + system), both per second over the window.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time


def snapshot(pid: int) -> dict[str, tuple[str, int, int]]:
    """Thread id -> (name, voluntary switches, CPU ticks) of one process."""
    threads = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            name = (task / 'comm').read_text().strip()
            status = (task / 'status').read_text()
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue   # the thread ended
        switches = next(int(line.split()[1]) for line in status.splitlines()
                        if line.startswith('voluntary_ctxt_switches'))
        threads[task.name] = (name, switches, int(fields[11]) + int(fields[12]))
    return threads


def find(name: str) -> int:
    found = subprocess.run(['pgrep', '-f', name], capture_output=True, text=True).stdout.split()
    others = [int(pid) for pid in found if int(pid) != os.getpid()]
    if not others:
        sys.exit(f'thread_wakeups: no process matches {name!r}')
    return others[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('names', nargs='+', help='patterns of the processes (pgrep -f)')
    parser.add_argument('--seconds', type=float, default=5.0)
    args = parser.parse_args()
    pids = {name: find(name) for name in args.names}
    ticks = os.sysconf('SC_CLK_TCK')
    before = {name: snapshot(pid) for name, pid in pids.items()}
    time.sleep(args.seconds)   # the measurement window
    after = {name: snapshot(pid) for name, pid in pids.items()}
    print(f'{"process":>24} {"thread":>16} {"wake-ups/s":>11} {"cpu %":>6}')
    for name, pid in pids.items():
        rows = []
        for tid, (thread, switches, cpu) in after[name].items():
            _, switches0, cpu0 = before[name].get(tid, (thread, 0, 0))
            rows.append((thread, (switches - switches0) / args.seconds,
                         100.0 * (cpu - cpu0) / ticks / args.seconds))
        label = f'{name} ({pid})'
        for thread, wakeups, cpu in sorted(rows, key=lambda row: -row[1]):
            if wakeups >= 1.0 or cpu > 0.0:
                print(f'{label:>24} {thread:>16} {wakeups:>11.1f} {cpu:>6.1f}')
                label = ''
    return 0


if __name__ == '__main__':
    sys.exit(main())
