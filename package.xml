<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tyre_wave_ros</name>
  <version>0.1.0</version>
  <description>Pinnington's analytical wave model of a pneumatic tyre (side-wall, belt, hub force, cavity) as a numpy library and a ROS 2 node.</description>
  <maintainer email="tyre-wave@example.com">tyre_wave_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tyre_wave_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The surrogate builds with one BLAS thread (threadpoolctl). python3-threadpoolctl is the Debian/Ubuntu
       package name; not verified as a rosdistro rosdep key. -->
  <exec_depend>python3-threadpoolctl</exec_depend>
  <!-- tyre-wave campaign and fit -\-starts (Dask). ros/rosdistro rosdep/python.yaml has no python3-dask or
       python3-distributed key (checked December 2026); these are the Debian/Ubuntu package names, which a
       rosdep key would map to. pip installs the exact pins of requirements.txt. -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <!-- The Dask dashboard (optional at run time); python3-bokeh-pip is the rosdistro key. -->
  <exec_depend>python3-bokeh-pip</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- rosbags (the bag tools, tyre_wave_ros/bag/) has no rosdep key: rosdistro's rosdep/python.yaml defines
       neither python3-rosbags nor python3-rosbags-pip (checked December 2026). Install it with pip
       (README, "On a normal ROS 2 Jazzy install"); the model, the node and the other commands do not need it. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
