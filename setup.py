"""ament_python package of flipper_control; executables land in lib/flipper_control."""

from glob import glob
from xml.etree import ElementTree

from setuptools import find_packages, setup

PACKAGE = 'flipper_control'
VERSION = ElementTree.parse('package.xml').getroot().findtext('version')   # its one owner

# Executable name = node name = file name (see DESIGN.md).
EXECUTABLES = {
    'flipper_model': 'flipper_control.tools.model_cli:main',
    'mock_hardware': 'flipper_control.nodes.mock_hardware:main',
    'servo_driver': 'flipper_control.nodes.servo_driver:main',
    'gait_phase': 'flipper_control.nodes.gait_phase:main',
    'estimator': 'flipper_control.nodes.estimator:main',
    'recorder': 'flipper_control.nodes.recorder:main',
    'replay': 'flipper_control.nodes.replay:main',
    'foxglove_server': 'flipper_control.nodes.foxglove_server:main',
    'state_publisher': 'flipper_control.nodes.state_publisher:main',
    'bringup': 'flipper_control.tools.bringup:main',
    'flipper_container': 'flipper_control.tools.container:main',
    'flipperctl': 'flipper_control.tools.flipperctl:main',
    'flipper_bag': 'flipper_control.tools.flipper_bag:main',
    'flipper_doctor': 'flipper_control.tools.doctor:main',
    'flipper_calibrate': 'flipper_control.tools.calibrate:main',
}

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*']),
    package_data={PACKAGE: ['py.typed', 'schemas/*.schema.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml', 'LICENSE', 'CHANGELOG.rst']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.rules')
         + glob('config/*.xml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/urdf', glob('urdf/*.urdf')),
        ('share/' + PACKAGE + '/foxglove', glob('foxglove/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flipper_control maintainers',
    maintainer_email='maintainers@flipper-control.dev',
    description='ROS 2 nodes for a frog-inspired swimmer with spreading soft flippers.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
