<!-- apomdp in place of the original αPOMDP policy_calculator node.

     export ROS_PACKAGE_PATH=/path/to/apomdp/ros:$ROS_PACKAGE_PATH
     roslaunch apomdp policy_calculator.launch session:=alice

     The robot's conductor then calls apomdp/get_action as before:
         from apomdp.srv import GetAction
         get_action = rospy.ServiceProxy("apomdp/get_action", GetAction)
         action = get_action([satisfaction, volume, distance]).action
     Each decision is published on /apomdp/policy_calculator/decision, the learned model
     (latched) on /apomdp/policy_calculator/model. Relaunching with the same db and session
     resumes the session where it stopped. -->
<launch>
  <arg name="scenario" default="real" doc="built-in scenario name or a scenario TOML file"/>
  <arg name="reward" default="isvr" doc="svr, isvr, msvr or a strategy (apomdp ros1 --help)"/>
  <arg name="session" default="robot" doc="session id: resumed if the db holds it"/>
  <arg name="db" default="$(env HOME)/.local/share/apomdp/robot.sqlite3"/>
  <arg name="extra" default="" doc="more apomdp ros1 options, e.g. --background --seed 3"/>
  <!-- apomdp executable, e.g. /opt/apomdp/.venv/bin/apomdp (default: the one on PATH) -->
  <arg name="apomdp" default="apomdp"/>
  <env name="APOMDP" value="$(arg apomdp)"/>
  <group ns="apomdp">
    <node pkg="apomdp" type="policy_calculator" name="policy_calculator" output="screen"
          required="true"
          args="--scenario $(arg scenario) --reward $(arg reward) --session $(arg session)
                --db $(arg db) $(arg extra)"/>
  </group>
</launch>
