<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>walker_heuristic</name>
  <version>0.1.0</version>
  <description>A hand-written gait for walker_ros: BipedalWalker's heuristic as a policy node.</description>
  <maintainer email="dev@example.com">walker_ros developers</maintainer>
  <license>MIT</license>

  <exec_depend>walker_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
