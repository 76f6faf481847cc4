"""A robot's ROS namespace, checked once, and every name derived from it.

Several robots share one ROS graph by running the same node set under different namespaces
(`bringup --namespace robot1`); relative topic names then resolve inside the namespace, while
/diagnostics stays absolute (diagnostic_updater's convention) with the node's fully
qualified name in each status name.
"""

import re

# A ROS name token: a letter or underscore, then letters, digits, underscores (rcl's rules).
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
DRIVER_NODE = 'servo_driver'
DRIVER_STATUS_SUFFIX = ': maestro'   # status name = <driver's fully qualified name> + this
ESTIMATOR_NODE = 'estimator'
ESTIMATOR_STATUS_SUFFIX = ': model'   # status name = <estimator's fully qualified name> + this


class NamespaceError(ValueError):
    """A namespace that is not a valid ROS namespace."""


def robot_namespace(text: str) -> str:
    """Return '/robot1' for 'robot1', '/robot1' or '/robot1/'; '' for the root namespace."""
    tokens = [token for token in text.strip().strip('/').split('/') if token]
    bad = [token for token in tokens if not _TOKEN.fullmatch(token)]
    if bad or '//' in text.strip().strip('/'):
        raise NamespaceError(f'namespace {text!r} is not a ROS namespace (tokens of letters, '
                             'digits and _, not starting with a digit, separated by /)')
    return '/' + '/'.join(tokens) if tokens else ''


def robot_name(namespace: str) -> str:
    """Return the namespace as one file-name word: '/fleet/robot1' -> 'fleet_robot1'."""
    return robot_namespace(namespace).strip('/').replace('/', '_')


def namespace_ros_args(namespace: str) -> list[str]:
    """Return the --ros-args remapping that puts a node in the namespace (none for root)."""
    return ['-r', f'__ns:={namespace}'] if namespace else []


def driver_status_name(namespace: str) -> str:
    """Return the name of the driver's status on /diagnostics for this namespace."""
    return f'{namespace}/{DRIVER_NODE}{DRIVER_STATUS_SUFFIX}'


def estimator_status_name(namespace: str) -> str:
    """Return the name of the estimator's status on /diagnostics for this namespace."""
    return f'{namespace}/{ESTIMATOR_NODE}{ESTIMATOR_STATUS_SUFFIX}'


def frame_id(namespace: str, frame: str) -> str:
    """Return this robot's id of a frame: 'robot1/base_link' under /robot1 (a tf prefix).

    Frames of several robots then never collide in one viewer or on one /tf; each robot
    has its own odom (robot1/odom, REP 105). A shared map frame is the user's to add.
    """
    name = robot_name(namespace)
    return f'{name}/{frame}' if name else frame


def driver_status(array, namespace: str):
    """Return this robot's driver status from a DiagnosticArray, or None (another robot's)."""
    name = driver_status_name(namespace)
    return next((status for status in array.status if status.name == name), None)
