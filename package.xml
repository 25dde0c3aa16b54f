<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gear_vibration_sim</name>
  <version>0.1.0</version>
  <description>Spur-gear pair with a tooth-root crack: mesh stiffness, 6-DOF dynamics, real-time vibration simulator node, crack monitor and MCAP recording (after Ren et al., Machines 2022, 10, 664).</description>
  <maintainer email="gear-vibration-sim@example.org">gear_vibration_sim developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Runtime dependencies, the same as setup.py's install_requires; rosdep keys from
       rosdistro's rosdep/base.yaml and python.yaml. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>
  <!-- mcap (the MCAP reader and writer, with zstandard, which it requires) has no rosdep key:
       install it with pip ("pip install 'mcap>=1.1'"), or let
       "pip install ." install it with the package. Optional: matplotlib for the plots
       (rosdep key python3-matplotlib, pip extra [plot]); Dask distributed for
       scenario and score on a cluster (rosdep key python3-distributed, pip extra [cluster]); lz4
       only to read lz4-compressed recordings (pip install lz4). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
