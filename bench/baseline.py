"""What the benchmarks share: a baseline checked out beside this tree, and CPU stress."""

from collections.abc import Callable
import contextlib
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def worktree(ref: str | None):
    """Check ref out into a temporary git worktree (None: yield None); remove it afterwards."""
    if not ref:
        yield None
        return
    folder = Path(tempfile.mkdtemp(prefix='flipper_baseline_'))
    subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', str(folder), ref],
                   check=True, capture_output=True)
    try:
        yield folder
    finally:
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', str(folder)],
                       capture_output=True)


@contextlib.contextmanager
def stress(count: int, preexec: Callable[[], None] | None = None):
    """Count CPU-bound processes for the duration."""
    workers = [subprocess.Popen([sys.executable, '-c', 'while True: pass'], preexec_fn=preexec)
               for _ in range(count)]
    try:
        yield
    finally:
        for worker in workers:
            worker.kill()
            worker.wait()
