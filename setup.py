"""ament_python package: installs with `colcon build` (ROS layout) or `pip install -e .`."""

from glob import glob

from setuptools import find_packages, setup

package_name = "glider_adcp_nav"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    package_data={package_name: ["simulation/scenarios/*.yaml", "data/*.yaml"]},
    python_requires=">=3.10",
    # The Python dependencies, declared once (package.xml carries their rosdep keys).
    # rclpy and the message packages come from the ROS install, or on a machine without
    # ROS from requirements-ros-wheels.txt.
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "pyyaml>=6",
        "netCDF4>=1.6",
        # reads a basestation file's variables lazily (io/hdf5_netcdf.py): netCDF4 builds
        # ~700 variable objects on open, more than the dive's solve costs
        "h5py>=3.8",
        "matplotlib>=3.6",
        "rosbags>=0.10",
        "mcap>=1.1",
        # the C parser of rosbags' YAML library: opening a bag (metadata.yaml and its QoS
        # strings) drops from ~60 to ~10 ms, a third of reading a dive's bag
        "ruamel.yaml.clib>=0.2.7; platform_python_implementation == 'CPython'",
        "tqdm>=4.60",  # progress of mission processing (delay= needs 4.60)
        "threadpoolctl>=3.1",
    ],
    # cfchecker checks the products' CF compliance in the tests; it needs the UDUNITS-2
    # C library (Debian libudunits2-0, installed by .ci/bootstrap when missing).
    extras_require={"test": ["pytest>=7,<9", "hypothesis>=6.80", "cfchecker>=4.1",
                             "ruff>=0.6"]},
    zip_safe=True,
    maintainer="glider_adcp_nav developers",
    maintainer_email="dev@glider-adcp-nav.invalid",
    description="Doppler-aided glider navigation and ocean current profiles (ROS 2 Jazzy).",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "glider-adcp-nav = glider_adcp_nav.cli:main",
            "estimator_node = glider_adcp_nav.nodes.estimator_node:main",
            "postdive_node = glider_adcp_nav.nodes.postdive_node:main",
            "replay_node = glider_adcp_nav.nodes.replay_node:main",
            "recorder_node = glider_adcp_nav.nodes.recorder_node:main",
            "onboard_node = glider_adcp_nav.nodes.onboard:main",
        ],
    },
)
