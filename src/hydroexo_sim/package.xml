<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hydroexo_sim</name>
  <version>0.1.0</version>
  <description>The hydraulic leg exoskeleton as a machine, in pure Python (no ROS): its parameters and
    equations (leg dynamics, single-rod cylinders, servo valves with relief and check valves, the
    human-machine interface), compiled with CasADi, and the simulated plant built on them. The
    controllers' design model uses the same equations; the ROS node of the plant is in
    hydroexo_control.</description>
  <maintainer email="hydroexo@example.com">hydroexo</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- CasADi: no rosdep key in the ROS index; installed from PyPI (requirements/runtime.txt) -->
  <exec_depend>python3-casadi</exec_depend>
  <!-- optional: finds config/ in an installed share directory -->
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
