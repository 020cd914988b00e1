"""Install fes_bringup (ament_python): the package, launch files, configuration, executables."""

import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_bringup'
# The parts of the repository's config/ this package installs (fes_common.config finds them).
CONFIG_KINDS = ('bringup',)

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        (f'share/{PACKAGE_NAME}/launch', sorted(glob.glob('launch/*.launch.py'))),
    ] + [
        (f'share/{PACKAGE_NAME}/config/{kind}', sorted(glob.glob(f'../../config/{kind}/*.yaml')))
        for kind in CONFIG_KINDS
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FES ROS maintainers',
    maintainer_email='maintainers@fes-ros.org',
    description='Bring-up: graph, launch files, session, live view, soak, timing, benchmarks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tune_sit_down = fes_bringup.sweeps.tune:main',
            'live_view = fes_bringup.live_view:main',
        ],
    },
)
