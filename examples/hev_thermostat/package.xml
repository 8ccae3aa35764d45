<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hev_thermostat</name>
  <version>0.1.0</version>
  <description>Example strategy plug-in: a rule-based thermostat (charge-depleting / charge-sustaining) energy management.</description>
  <maintainer email="maintainers@hev-aecms.invalid">HEV AECMS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hev_ecms_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
