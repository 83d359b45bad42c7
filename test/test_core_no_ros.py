"""The core must import without ROS, rosbags or netCDF4 (usable from a notebook)."""

import subprocess
import sys


def test_core_imports_no_ros_or_file_libraries():
    code = (
        "import sys, glider_adcp_nav, glider_adcp_nav.dive, glider_adcp_nav.frames, "
        "glider_adcp_nav.geodesy, glider_adcp_nav.seawater, glider_adcp_nav.config, "
        "glider_adcp_nav.estimators\n"
        "import importlib, pkgutil\n"
        "for sub in ('estimators', 'simulation'):\n"
        "    pkg = importlib.import_module('glider_adcp_nav.' + sub)\n"
        "    for m in pkgutil.iter_modules(pkg.__path__):\n"
        "        importlib.import_module(f'glider_adcp_nav.{sub}.{m.name}')\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rosbags', 'netCDF4', 'mcap', 'sensor_msgs', 'msg_adapters', 'matplotlib')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "", f"core pulled in: {out.stdout.strip()}"
