<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mapval_ros</name>
  <version>0.1.0</version>
  <description>Online validation of semantic segmentation against OpenStreetMap roads (von Rueden et al., ICPR 2020).</description>
  <maintainer email="mapval@example.org">mapval_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- What the code imports: the rclpy layer, and the message packages of the topics it uses
       (the replayer imports the types a converted bag holds: sensor_msgs, geometry_msgs, tf2_msgs). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- launch/validator.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- osmium (pyosmium), rosbags, mcap, zstandard, lz4 and isal have no rosdep keys we can rely on: they are
       install_requires in setup.py; on a ROS install: pip install osmium rosbags mcap zstandard lz4 isal
       (and for the tests: hypothesis mcap-ros2-support). Lanelet2 HD maps need the optional lanelet2 Python
       package (setup.py's hdmap extra: pip install lanelet2, or the ROS package lanelet2_python). mapval study
       needs matplotlib and Dask distributed (setup.py's study extra: pip install matplotlib distributed) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
