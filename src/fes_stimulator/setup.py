"""Install fes_stimulator (ament_python): the package, its marker, manifest and executables."""

import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_stimulator'
# The parts of the repository's config/ this package installs (fes_common.config finds them).
CONFIG_KINDS = ('stimulator',)

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
    ] + [
        (f'share/{PACKAGE_NAME}/config/{kind}', sorted(glob.glob(f'../../config/{kind}/*.yaml')))
        for kind in CONFIG_KINDS
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FES ROS maintainers',
    maintainer_email='maintainers@fes-ros.org',
    description='ScienceMode1/2 RehaStim drivers, safety envelope and device emulator.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'stimulator = fes_stimulator.stimulator_node:main',
            'stimulator_emulator = fes_stimulator.emulator_node:main',
        ],
    },
)
