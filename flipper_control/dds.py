"""How our processes set up DDS (Fast DDS), unless the user already did.

No rclpy import: it runs before the first participant exists (the XML profile and the
transports are read when Fast DDS creates it), in nodes, tools and the test session.
"""

import os

FASTDDS_PROFILE = 'fastdds_profile.xml'   # in config/: a participant's announcement period


def configure_dds(environ: dict = os.environ) -> None:
    """Set Fast DDS up for this process unless the user already did (another RMW: nothing).

    Our profile (config/fastdds_profile.xml): announce every 0.5 s, so a tool that joins
    finds the running services within 0.5 s, not 3 s. UDPv4 only: with Fast DDS's default
    shared-memory transport, publish() blocked for 0.1-0.33 s while other processes were
    starting and matching (1 watchdog trip in 2 of 4 demo runs; with UDPv4 only, 0 in 4).
    Asynchronous publication: Jazzy's default, synchronous, blocked gait_phase's publish up
    to 0.32 s while a participant joined (bench/churn.py: 3 watchdog trips in 2 min of
    operators joining; asynchronous: 1, largest gap 0.11 s, wire latency no worse). Figures:
    docs/benchmarks.md.
    """
    from flipper_control.yaml_file import package_share

    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return
    if {'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'} & environ.keys():
        return   # the user's profile decides it all (Fast DDS 2.x, 3.x names)
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(package_share() / 'config' / FASTDDS_PROFILE)
    environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    environ.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', 'ASYNCHRONOUS')
