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
  <exec_depend>service_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tyre_wave_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- rosbags: the bag tools (tyre_wave_ros/bag/); rosdistro's key installs it with pip. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- Optional, not declared here because rosdistro has no rosdep key (not even a -pip one) for them:
       dask and distributed (tyre-wave campaign, tyre-wave fit -\-starts; without them these two say so in one
       line) and threadpoolctl (one BLAS thread for surrogate builds and fits; without it they use the BLAS's
       own thread count, with one warning). The README ("On a normal ROS 2 Jazzy install") installs them with
       pip at the versions of requirements.txt, with bokeh for the Dask dashboard. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
