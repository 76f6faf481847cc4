"""CPU, wakeups and memory per process of the node set swimming on the mock, against a baseline.

Run: source scripts/env.sh && python bench/cpu_budget.py [--seconds 30] [--rate 50]
     [--no-record] [--no-foxglove] [--no-client] [--stress N] [--baseline REF]
     [--compose servo_driver,gait_phase,estimator | --no-compose] [--threads PROCESSES]
Starts bringup (mock, servo_driver, gait_phase, estimator, state_publisher, recorder,
foxglove_server) with
a continuous swim (flipper/start) at --rate Hz, one Foxglove client streaming (Foxglove's own,
test/foxglove_client) unless --no-client, waits 3 s, then samples /proc for bringup and
every child over --seconds, with the unit (bench/reference_node.py, a bare 50 Hz rclpy
node run beside them): CPU in % of one core and in units (user + system), voluntary context
switches per second over all threads (wakeups) and RSS; then the driver's command latency
p50 / p99 / max from its diagnostics. The same run measures the baseline REF (default: the
commit this round started from) checked out into a temporary worktree, with this install's
interface package, and prints the ratio. --stress N repeats both with N CPU-bound processes.
"""

import argparse
import contextlib
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test'), str(ROOT / 'bench')]
from baseline import stress, worktree  # noqa: E402
from foxglove_peer import FoxgloveClient  # noqa: E402

from flipper_control.tools.bringup import foxglove_address  # noqa: E402

TICK = os.sysconf('SC_CLK_TCK')
BASELINE_REF = 'aa09e70'   # main when this round started (before the live view and the budget)
ROBOT_SIDE = ('servo_driver', 'gait_phase', 'estimator', 'recorder', 'container')   # composed
REFERENCE = 'reference'   # bench/reference_node.py: the CPU unit, measured in the same window
STREAMED = ('/joint_states', '/flipper/estimate', '/flipper/command', '/diagnostics')


def descendants(pid: int) -> dict[str, int]:
    """Node name -> pid of bringup's children (from their `-m flipper_control.nodes.X`)."""
    found = {'bringup': pid}
    for task in Path(f'/proc/{pid}/task').iterdir():
        for child in (task / 'children').read_text().split():
            argv = Path(f'/proc/{child}/cmdline').read_bytes().split(b'\0')
            module = next((a.decode() for a in argv if a.startswith(b'flipper_control.')), '')
            found[module.rsplit('.', 1)[-1] or child] = int(child)
    return found


def cpu_seconds(stat: Path) -> float:
    """User + system CPU seconds in a /proc stat file (a process's or a thread's)."""
    fields = stat.read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def sample(pid: int) -> tuple[float, int, int]:
    """(CPU seconds, voluntary context switches of all threads, RSS kB) of a process."""
    switches = 0
    for task in Path(f'/proc/{pid}/task').iterdir():
        for line in (task / 'status').read_text().splitlines():
            if line.startswith('voluntary_ctxt_switches'):
                switches += int(line.split()[1])
    rss = next(int(line.split()[1]) for line in Path(f'/proc/{pid}/status').read_text()
               .splitlines() if line.startswith('VmRSS'))
    return cpu_seconds(Path(f'/proc/{pid}/stat')), switches, rss


def thread_seconds(pid: int) -> dict[str, float]:
    """CPU seconds per thread name of a process (threads of one name summed)."""
    seconds: dict[str, float] = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        with contextlib.suppress(OSError):   # a thread that ended
            name = (task / 'comm').read_text().strip()
            seconds[name] = seconds.get(name, 0.0) + cpu_seconds(task / 'stat')
    return seconds


def params_file(tree: Path, folder: Path, rate: float) -> Path:
    """Write the tree's own params file with the gait at --rate; return its path."""
    params = yaml.safe_load((tree / 'config' / 'flipper_params.yaml').read_text())
    for key, section in params.items():
        if key.endswith('gait_phase'):
            section['ros__parameters']['rate'] = float(rate)
    path = folder / f'params_{tree.name}.yaml'
    path.write_text(yaml.safe_dump(params))
    return path


def start_set(tree: Path, folder: Path, args) -> subprocess.Popen:
    """Bringup of a tree (its own Python code, this install's messages)."""
    help_text = subprocess.run([sys.executable, '-m', 'flipper_control.tools.bringup', '--help'],
                               cwd=tree, env=_env(tree), capture_output=True, text=True).stdout
    options = ['--link', str(folder / f'maestro_{tree.name}'), '--runs-dir', str(folder),
               '--params-file', str(params_file(tree, folder, args.rate))]
    if not args.record:
        options.append('--no-record')
    if tree == ROOT and args.compose is not None:   # the baseline runs its own default
        options += ['--compose', args.compose] if args.compose else ['--no-compose']
    if '--foxglove-port' in help_text:
        options += ['--no-foxglove'] if not args.foxglove else ['--foxglove-port', '0']
    return subprocess.Popen([sys.executable, '-m', 'flipper_control.tools.bringup', *options],
                            cwd=tree, env=_env(tree), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _env(tree: Path) -> dict:
    return {**os.environ, 'PYTHONPATH': f'{tree}:{os.environ.get("PYTHONPATH", "")}'}


def _client(folder: Path, timeout: float = 30.0):
    """Return a Foxglove client streaming the set's topics (SystemExit if none serves)."""
    deadline = time.monotonic() + timeout
    while not (addresses := [a for run in folder.glob('run-*') if (a := foxglove_address(run))]):
        if time.monotonic() > deadline:
            raise SystemExit(f'cpu_budget: no Foxglove address in {folder} after {timeout:g} s')
        time.sleep(0.1)
    client = FoxgloveClient(addresses[0])
    client.wait_for(lambda: set(STREAMED) <= client.channels().keys(), 30.0, 'channels')
    for topic in (*STREAMED, '/tf', '/flipper/membrane'):
        client.send('subscribe', topic=topic, raw=True)
    return client


def measure(tree: Path, parent: Path, args) -> dict:
    """Run the set from a tree; return per-process figures and the driver's latency."""
    folder = Path(tempfile.mkdtemp(prefix=f'{tree.name}_', dir=parent))   # this run's own
    bringup = start_set(tree, folder, args)
    reference = subprocess.Popen([sys.executable, str(ROOT / 'bench' / 'reference_node.py')],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    client = None
    try:
        subprocess.run(['flipperctl', '--timeout', '60', 'start'], check=True,
                       capture_output=True, timeout=90)
        if args.foxglove and args.client:
            client = _client(folder)
        time.sleep(3.0)
        pids = {**descendants(bringup.pid), REFERENCE: reference.pid}
        watched = {name: pids[name] for name in args.threads if name in pids}
        before = {name: sample(pid) for name, pid in pids.items()}
        threads_before = {name: thread_seconds(pid) for name, pid in watched.items()}
        start = time.monotonic()
        time.sleep(args.seconds)
        elapsed = time.monotonic() - start
        after = {name: sample(pid) for name, pid in pids.items()}
        threads = {name: {thread: (seconds - threads_before[name].get(thread, 0.0)) / elapsed
                          * 100 for thread, seconds in thread_seconds(pid).items()}
                   for name, pid in watched.items()}
        status = subprocess.run(['flipperctl', 'status'], capture_output=True, text=True,
                                timeout=60).stdout
    finally:
        if client is not None:
            client.close()
        bringup.send_signal(signal.SIGINT)
        reference.send_signal(signal.SIGINT)
        for process in (bringup, reference):   # a run must leave nothing running
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    figures = {name: ((after[name][0] - before[name][0]) / elapsed * 100,
                      (after[name][1] - before[name][1]) / elapsed, after[name][2] / 1024)
               for name in pids}
    latency = dict(re.findall(r'command_latency_(p50|p99|max)_ms=([\d.]+)', status))
    return {'processes': figures, 'client': client is not None, 'threads': threads,
            'latency': ', '.join(f'{k} {v} ms' for k, v in latency.items()) or 'none reported'}


def report(title: str, result: dict, baseline: dict | None) -> None:
    """Print each process in % and in units; the baseline in its own window's units.

    Each set is measured in its own window with its own reference: a host that speeds up or
    slows down between the two windows moves both the set and its unit.
    """
    print(title)
    print(f'  {"process":>16} {"cpu %":>6} {"units":>6} {"wakeups/s":>9} {"rss MB":>7}'
          + (f' {"baseline units":>14} {"ratio":>6}' if baseline else ''))
    processes = dict(result['processes'])
    unit = processes.pop(REFERENCE)[0]
    old_unit = baseline['processes'][REFERENCE][0] if baseline else None
    print(f'  {"1 unit":>16} {unit:>6.1f} {1:>6.2f}   (a bare rclpy node: 50 Hz timer, Float64'
          + (f"; {old_unit:.1f} % in the baseline's window)" if baseline else ')'))
    for name, (cpu, wakeups, rss) in processes.items():
        line = f'  {name:>16} {cpu:>6.1f} {cpu / unit:>6.2f} {wakeups:>9.0f} {rss:>7.1f}'
        if baseline and name in baseline['processes']:
            old = baseline['processes'][name][0] / old_unit
            line += f' {old:>14.2f} {cpu / unit / old if old else float("nan"):>6.2f}'
        print(line)
    for label, names in (('robot side', ROBOT_SIDE), ('robot side + foxglove_server',
                                                      (*ROBOT_SIDE, 'foxglove_server')),
                         ('all', tuple(processes))):
        total = sum(processes[n][0] for n in names if n in processes) / unit
        line = f'  {label:>28}: {total * unit:5.1f} % = {total:4.2f} units'
        if baseline:
            old = sum(baseline['processes'][n][0] for n in names
                      if n in baseline['processes'] and n != REFERENCE) / old_unit
            line += (f'  (baseline {old:4.2f} units, '
                     f'ratio {total / old if old else float("nan"):.2f})')
        print(line)
    print(f'  driver command latency: {result["latency"]}')
    for name, threads in result['threads'].items():
        busiest = sorted(threads.items(), key=lambda item: -item[1])
        print(f'  {name} by thread (units): ' + ', '.join(
            f'{thread} {cpu / unit:.2f}' for thread, cpu in busiest if cpu / unit >= 0.01))
    if baseline:
        print(f'  baseline driver: {baseline["latency"]}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--rate', type=float, default=50.0, help='gait command rate (Hz)')
    parser.add_argument('--no-record', dest='record', action='store_false')
    parser.add_argument('--no-foxglove', dest='foxglove', action='store_false')
    parser.add_argument('--no-client', dest='client', action='store_false')
    parser.add_argument('--stress', type=int, default=0, metavar='N')
    parser.add_argument('--compose', metavar='NODES', help="bringup's --compose (this tree)")
    parser.add_argument('--no-compose', dest='compose', action='store_const', const='',
                        help="bringup's --no-compose (this tree): every node apart")
    parser.add_argument('--baseline', default=BASELINE_REF, help="git ref; '' = none")
    parser.add_argument('--threads', default='', type=lambda text: text.split(',') if text
                        else [], metavar='PROCESSES',
                        help="also print these processes' CPU by thread name, comma-separated")
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '78')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    folder = Path(tempfile.mkdtemp(prefix='flipper_cpu_'))
    loads = [0] + ([args.stress] if args.stress else [])
    with contextlib.ExitStack() as stack:
        baseline_tree = stack.enter_context(worktree(args.baseline)) if args.baseline else None
        for load in loads:
            with stress(load):
                result = measure(ROOT, folder, args)
                old = measure(baseline_tree, folder, args) if baseline_tree else None
            client = 'one Foxglove client streaming' if result['client'] else 'no client'
            report(f'node set swimming on the mock at {args.rate:g} Hz, {args.seconds:g} s, '
                   f'{load} stress processes, {client}; CPU in % of one core'
                   + (f'; baseline {args.baseline}' if old else ''), result, old)


if __name__ == '__main__':
    main()
