"""Install tendon_grasp_ros as an ament_python package (colcon) or with pip."""

from glob import glob

from setuptools import find_packages, setup

package_name = "tendon_grasp_ros"

# Libraries that Ubuntu ships as python3-* packages (declared in package.xml too), so a
# colcon build on a ROS install finds them already present.
# python-can >= 4: hardware/sim/bus.py relies on the virtual interface's internals
# (can.interfaces.virtual.channels_lock and VirtualBus.channel, the list of receive queues).
install_requires = ["setuptools", "numpy", "scipy", "PyYAML", "python-can>=4.0"]

# Libraries from PyPI only, and the ROS 2 Jazzy wheels for a plain Python 3.11 venv.
pypi_requires = [
    "cantools>=39",
    "mcap>=1.1",
    "rosbags>=0.9",  # message definitions and CDR of bags at run time (bag/reader.py)
    "tqdm",
    "matplotlib",
]
ros_wheels = ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"]
# `tendon-grasp view`: the Foxglove SDK's WebSocket server (MIT), on PyPI only.
view_requires = ["foxglove-sdk>=0.30"]

setup(
    name=package_name,
    version="0.5.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml", "LICENSE"]),
        (f"share/{package_name}/config", sorted(glob("config/*"))),
        (f"share/{package_name}/launch", sorted(glob("launch/*.launch.py"))),
        (f"share/{package_name}/foxglove", sorted(glob("foxglove/*.json"))),
    ],
    install_requires=install_requires,
    extras_require={
        # colcon test (setuptools >= 72 drops tests_require) reads the 'test' extra.
        "test": [
            "pytest",
            "pytest-timeout",
            "pytest-random-order",
            "pytest-xdist",  # the unit tier over every core (scripts/test.sh -m "not rig")
            "hypothesis",
            "ruff==0.17.8",  # pinned: another release may format the same code otherwise
            "dask[distributed]",
            "websockets>=12",  # test_view.py's Foxglove WebSocket client
        ],
        "pypi": pypi_requires,
        "ros": ros_wheels,
        "distributed": ["dask[distributed]"],
        "view": view_requires,
    },
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="tendon_grasp_ros maintainers",
    maintainer_email="maintainers@tendon-grasp.invalid",
    description="Grasp test rig of a tendon-driven robotic hand: prediction, control, recording.",
    license="Apache-2.0",
    license_files=["LICENSE"],
    entry_points={
        "console_scripts": [
            "tendon-grasp = tendon_grasp_ros.cli:main",
            "tension_controller = tendon_grasp_ros.nodes.tension_controller:main",
            "jr3_node = tendon_grasp_ros.nodes.jr3_node:main",
            "sim_rig = tendon_grasp_ros.nodes.sim_rig:main",
            "theory_node = tendon_grasp_ros.nodes.theory_node:main",
            "experiment_node = tendon_grasp_ros.nodes.experiment_node:main",
            "replay_node = tendon_grasp_ros.nodes.replay_node:main",
        ],
    },
)
