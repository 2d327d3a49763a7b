"""Packaging of hydroexo_sim (ament_python).

Works both with colcon in a ROS 2 workspace and with `pip install -e` into the project venv
(tools/bootstrap.sh). Run-time dependencies are not declared here: they come from
requirements/runtime.txt pinned by requirements/constraints.txt (ROS 2 Jazzy from PyPI wheels),
or from the ROS 2 install in a colcon workspace (package.xml).
"""
from setuptools import find_packages, setup

package_name = 'hydroexo_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'tests', 'tests.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='hydroexo',
    maintainer_email='hydroexo@example.com',
    description='Simulated plant of the hydraulic leg exoskeleton',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [],
    },
)
