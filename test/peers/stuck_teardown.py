"""Throwaway peer: a node, run by our process entry, whose destroy_node never returns.

It stands for a library that loops in its teardown (rclpy's destroy_node once looped in
`while self._guards:` with SIGINT and SIGTERM ignored); argv[1] = 'python' loops in Python,
'gil' blocks in one C call that holds the GIL (the faulthandler backstop).
"""

import ctypes
import sys

from rclpy.node import Node

from flipper_control.nodes.common import run_node


class StuckTeardown(Node):
    def __init__(self) -> None:
        super().__init__('stuck_teardown')
        self.create_timer(0.05, lambda: print('spinning', flush=True))

    def finish(self) -> None:
        print('parked', flush=True)   # the node's own stop ran: the hardware is safe

    def destroy_node(self) -> None:
        if sys.argv[1] == 'gil':
            ctypes.PyDLL(None).pause()       # PyDLL keeps the GIL held across the call
        while True:
            pass


if __name__ == '__main__':
    sys.exit(run_node(StuckTeardown, sys.argv[:1]))
