"""How our processes set up DDS (Fast DDS), unless the user already did.

No rclpy import: it runs before the first participant exists (the XML profile and the
transports are read when Fast DDS creates it), in nodes, tools and the test session.
"""

import hashlib
import os
from pathlib import Path
import socket
import tempfile
import xml.etree.ElementTree as ElementTree

FASTDDS_PROFILE = 'fastdds_profile.xml'   # in config/: a participant's announcement period
FASTDDS_XML_NAMESPACE = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'
# rmw_fastrtps's own for LOCALHOST: the participants per host that unicast discovery reaches.
LOCALHOST_PEERS_RANGE = 32
LOCALHOST_TRANSPORT_ID = 'flipper_control_udpv4'
# The profile configure_dds chose, so that a child it is inherited by knows it is not the
# user's: one that sets ROS_AUTOMATIC_DISCOVERY_RANGE or ROS_STATIC_PEERS of its own gets
# a profile to match them.
CHOSEN_PROFILE = 'FLIPPER_CONTROL_DDS_PROFILE'
PROFILE_VARIABLES = {'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'}
PUBLICATION_MODE = 'RMW_FASTRTPS_PUBLICATION_MODE'
# The publication mode configure_dds chose, so that a child that inherits it may choose its
# own (a node that publishes off the control path takes SYNCHRONOUS) where a user's stays.
CHOSEN_PUBLICATION_MODE = 'FLIPPER_CONTROL_PUBLICATION_MODE'


class DiscoveryError(ValueError):
    """A discovery setting rmw would refuse with a traceback (a peer that does not resolve)."""


def configure_dds(environ: dict = os.environ, synchronous_publication: bool = False) -> None:
    """Set Fast DDS up for this process unless the user already did (another RMW: nothing).

    Our profile (config/fastdds_profile.xml): announce every 0.5 s, so a tool that joins
    finds the running services within 0.5 s, not 3 s. UDPv4 only: with Fast DDS's default
    shared-memory transport, publish() blocked for 0.1-0.33 s while other processes were
    starting and matching (1 watchdog trip in 2 of 4 demo runs; with UDPv4 only, 0 in 4).
    Asynchronous publication: Jazzy's default, synchronous, blocked gait_phase's publish up
    to 0.32 s while a participant joined (bench/churn.py: 3 watchdog trips in 2 min of
    operators joining; asynchronous: 1, largest gap 0.11 s, wire latency no worse). But it
    costs the publisher a hand-over to Fast DDS's sending thread per message and reader
    (bench/reader_cost.py: 12.4 against 4.7 % of a core for 100 messages/s to 3 readers), so a
    process whose publishing is off the control path (synchronous_publication: the
    estimator, the mock, ...) publishes synchronously. Figures: docs/benchmarks.md. Raises
    DiscoveryError for a static peer that does not resolve.
    """
    from flipper_control.yaml_file import package_share

    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return
    chosen = environ.get(CHOSEN_PROFILE)
    ours = chosen is not None and chosen == environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    if PROFILE_VARIABLES & environ.keys() and not ours:
        return   # the user's profile decides it all (Fast DDS 2.x, 3.x names)
    _choose_publication_mode(environ, 'SYNCHRONOUS' if synchronous_publication
                             else 'ASYNCHRONOUS')
    if ours and environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'SYSTEM_DEFAULT':
        return   # the rest inherited whole from one of our processes
    profile = package_share() / 'config' / FASTDDS_PROFILE
    peers = _localhost_static_peers(environ)
    if peers is None:
        environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    else:
        # rmw_fastrtps's LOCALHOST adds shared memory whatever FASTDDS_BUILTIN_TRANSPORTS
        # says, and a port a killed process left cut new participants off (docs/deployment.md).
        # The same discovery on UDPv4 alone, in our profile; rmw must not see LOCALHOST then.
        try:
            profile = write_localhost_profile(profile, peers)
            environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
        except OSError:   # no writable temporary folder: rmw's own LOCALHOST, as before
            pass
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = environ[CHOSEN_PROFILE] = str(profile)


def _choose_publication_mode(environ: dict, mode: str) -> None:
    """Set the publication mode unless the user set one (ours, inherited, may be changed)."""
    current = environ.get(PUBLICATION_MODE)
    if current is not None and current != environ.get(CHOSEN_PUBLICATION_MODE):
        return
    environ[PUBLICATION_MODE] = environ[CHOSEN_PUBLICATION_MODE] = mode


def _localhost_static_peers(environ: dict) -> list[str] | None:
    """Return ROS_STATIC_PEERS as IPv4 addresses under LOCALHOST discovery, else None.

    Raise DiscoveryError naming a peer that does not resolve, where rmw uses the peers
    (LOCALHOST, SUBNET): rmw's own refusal is a traceback from node creation.
    """
    discovery_range = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    localhost = discovery_range == 'LOCALHOST' or (
        discovery_range == '' and environ.get('ROS_LOCALHOST_ONLY') == '1')
    if not localhost and discovery_range != 'SUBNET':
        return None
    names = [name.strip() for name in environ.get('ROS_STATIC_PEERS', '').split(';')]
    addresses = []
    for name in filter(None, names):
        try:
            addresses.append(socket.gethostbyname(name))
        except OSError as error:
            raise DiscoveryError(f'ROS_STATIC_PEERS: {name!r} does not resolve to an IPv4 '
                                 f'address ({error.strerror or error})') from None
    return addresses if localhost else None


def localhost_profile_text(profile: Path, peers: list[str]) -> str:
    """Return our profile with rmw_fastrtps's LOCALHOST discovery on UDPv4 alone.

    As rmw does: no multicast (a unicast metatraffic locator stops the default one), and
    unicast announcements to participants 0-31 at 127.0.0.1 and at each static peer.
    """
    ElementTree.register_namespace('', FASTDDS_XML_NAMESPACE)
    tree = ElementTree.parse(profile)

    def element(parent: ElementTree.Element, tag: str, text: str | None = None):
        child = ElementTree.SubElement(parent, f'{{{FASTDDS_XML_NAMESPACE}}}{tag}')
        child.text = text
        return child

    profiles = tree.getroot()
    descriptors = ElementTree.Element(f'{{{FASTDDS_XML_NAMESPACE}}}transport_descriptors')
    profiles.insert(0, descriptors)   # Fast DDS resolves userTransports while it parses
    descriptor = element(descriptors, 'transport_descriptor')
    element(descriptor, 'transport_id', LOCALHOST_TRANSPORT_ID)
    element(descriptor, 'type', 'UDPv4')
    element(descriptor, 'maxInitialPeersRange', str(LOCALHOST_PEERS_RANGE))
    rtps = profiles.find(f'.//{{{FASTDDS_XML_NAMESPACE}}}rtps')
    for tag, size_tag in (('sendBufferSize', 'sendSocketBufferSize'),
                          ('receiveBufferSize', 'listenSocketBufferSize')):
        size = rtps.find(f'{{{FASTDDS_XML_NAMESPACE}}}{size_tag}')
        if size is not None:   # our profile's socket buffers, on our own transport too
            element(descriptor, tag, size.text)
    element(element(rtps, 'userTransports'), 'transport_id', LOCALHOST_TRANSPORT_ID)
    element(rtps, 'useBuiltinTransports', 'false')
    builtin = rtps.find(f'{{{FASTDDS_XML_NAMESPACE}}}builtin')
    element(element(element(builtin, 'metatrafficUnicastLocatorList'), 'locator'), 'udpv4')
    initial_peers = element(builtin, 'initialPeersList')
    for address in ['127.0.0.1', *peers]:
        element(element(element(initial_peers, 'locator'), 'udpv4'), 'address', address)
    return ElementTree.tostring(profiles, encoding='unicode', xml_declaration=True)


def write_localhost_profile(profile: Path, peers: list[str]) -> Path:
    """Write localhost_profile_text where every process of this user finds it; return it.

    Named by its content, and written whole before it appears (os.replace), so processes
    starting together never read each other's half-written file.
    """
    text = localhost_profile_text(profile, peers)
    folder = Path(tempfile.gettempdir()) / f'flipper_control-dds-{os.getuid()}'
    folder.mkdir(mode=0o700, exist_ok=True)
    path = folder / f'localhost-{hashlib.sha256(text.encode()).hexdigest()[:16]}.xml'
    if not path.exists():
        partial = folder / f'.{path.name}.{os.getpid()}'
        partial.write_text(text)
        os.replace(partial, path)
    return path
