"""flipper_container: several of our nodes in one process, on one executor, by name.

The role of rclcpp's component_container for our Python nodes: one process (one
interpreter, one DDS participant's worth of threads, one executor's wake-ups) instead of
one per node. Nodes start in the order given and stop in reverse, so a servo_driver named
first parks last. Arguments after --ros-args apply to every node, as to a node process:
a params file's /**/<node> sections give each its own values, and a `-p` reaches every
node that declares it (docs/architecture.md, "Composition").

  flipper_container servo_driver gait_phase estimator --ros-args --params-file F -r __ns:=/robot1
"""

import argparse
import sys

from flipper_control.nodes import node_class, NODES
from flipper_control.nodes.common import run_nodes

CONTAINER = 'flipper_container'


def parse(argv: list[str]) -> tuple[list[str], list[str]]:
    """Split argv into the node names and the --ros-args part; exit 2 with one line if bad."""
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    parser = argparse.ArgumentParser(prog=CONTAINER, description=__doc__.splitlines()[0])
    parser.add_argument('nodes', nargs='+', choices=NODES, metavar='NODE',
                        help=f'nodes to run, in start order: {", ".join(NODES)}')
    names = parser.parse_args(argv[:split]).nodes
    if len(set(names)) != len(names):
        parser.error(f'a node is named twice: {" ".join(names)} (one of each per container)')
    return names, argv[split:]


def main(argv: list[str] | None = None) -> int:
    names, ros_args = parse(sys.argv[1:] if argv is None else argv)

    def build(built: list) -> None:
        for name in names:
            built.append(node_class(name)())
    return run_nodes(build, [CONTAINER, *ros_args], [node_class(name) for name in names])


if __name__ == '__main__':
    sys.exit(main())
