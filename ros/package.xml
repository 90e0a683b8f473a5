<?xml version="1.0"?>
<!-- Makes this folder the ROS package "apomdp" for roslaunch and rosrun (put it on
     ROS_PACKAGE_PATH); the node itself is the pip-installed `apomdp ros1`. -->
<package format="2">
  <name>apomdp</name>
  <version>0.1.0</version>
  <description>αPOMDP policy node: serves apomdp/get_action (apomdp/GetAction) like the original
    policy_calculator, learning every user step and re-planning.</description>
  <maintainer email="maintainers@apomdp.invalid">apomdp developers</maintainer>
  <license>GPL-3.0-or-later</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
</package>
