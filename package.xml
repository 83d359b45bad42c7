<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>glider_adcp_nav</name>
  <version>0.1.0</version>
  <description>
    Doppler-aided navigation for underwater gliders: absolute ocean current profiles and
    the underwater track from ADCP, attitude, depth, flight-model and GPS data
    (global inverse, state-space joint inversion, and an onboard sliding-window estimator).
  </description>
  <maintainer email="dev@glider-adcp-nav.invalid">glider_adcp_nav developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- ros2 launch glider_adcp_nav glider_adcp_nav.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Python dependencies (rosdep keys); the versions are declared in setup.py. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-netcdf4</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- mcap (io/bag.py streams a recording cut short, with no footer) has no rosdep key
       (python3-mcap is not one): `pip install mcap`. -->
  <!-- h5py: io/hdf5_netcdf.py reads Seaglider netCDF-4 files lazily (netCDF4 reads
       whatever it cannot) -->
  <exec_depend>python3-h5py</exec_depend>
  <!-- ruamel.yaml.clib (the C parser of rosbags' YAML library; bags open 6x faster)
       has no rosdep key (rosdistro rosdep/python.yaml): `pip install ruamel.yaml.clib`;
       without it rosbags falls back to its pure-Python parser. -->
  <!-- threadpoolctl (the CLI and the estimator node cap BLAS threads) has no rosdep key
       (rosdistro rosdep/python.yaml): `pip install threadpoolctl`. -->

  <test_depend>python3-pytest</test_depend>
  <!-- mcap-ros2-support (a test decodes our bags with a second library): pip. -->
  <test_depend>python3-hypothesis</test_depend>
  <!-- ruff (test/test_lint.py: the tree is lint-clean) has no rosdep key: pip. -->
  <!-- cfchecker (CF compliance of the products, tests only) has no rosdep key:
       `pip install cfchecker`; it needs the UDUNITS-2 C library (Debian libudunits2-0,
       which .ci/bootstrap installs when missing). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
