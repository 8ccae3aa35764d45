<!-- The HEV graph for a stock Jazzy install: `ros2 launch hev_experiments hev_graph.launch.xml driver:=moderate-3`.
     Same nodes and parameters files as `hev-run` (which starts the same executables as separate processes).
     Declarative on purpose: every executable and parameters file named here is checked by test/experiments. -->
<launch>
  <arg name="driver" default="moderate-3" description="driver name from config/drivers.yaml, or 'bag'"/>
  <arg name="strategy" default="aecms_style" description="a registered strategy: ecms | aecms_soc | aecms_style | aecms_style_soc or an installed plug-in (hev-run --help lists them)"/>
  <arg name="lambda_style" default="0.15" description="Eq. 30 gain"/>
  <arg name="time_mode" default="lockstep" description="lockstep | realtime"/>
  <arg name="bag" default="hev_run" description="output bag directory of the recorder"/>

  <node pkg="hev_bag_tools" exec="hev_bag_record" name="hev_bag_record" args="-o $(var bag)"/>
  <node pkg="hev_ecms_controller" exec="ecms_controller" name="ecms_controller" output="screen">
    <param from="$(find-pkg-share hev_ecms_controller)/config/ecms_controller.yaml"/>
    <param name="strategy" value="$(var strategy)"/>
    <param name="lambda_style" value="$(var lambda_style)"/>
    <param name="time_mode" value="$(var time_mode)"/>
    <param name="wait_for_nodes" value="style_recognizer,hev_bag_record"/>
  </node>
  <node pkg="hev_style_recognizer" exec="style_recognizer" name="style_recognizer" output="screen">
    <param from="$(find-pkg-share hev_style_recognizer)/config/style_recognizer.yaml"/>
    <param name="wait_for_nodes" value="ecms_controller,hev_bag_record"/>
  </node>
  <!-- the plant ends at the end of the cycle; on_exit="shutdown" then stops the whole launch (the recorder finalises) -->
  <node pkg="hev_plant_sim" exec="plant_sim" name="plant_sim" output="screen" on_exit="shutdown">
    <param from="$(find-pkg-share hev_plant_sim)/config/plant_sim.yaml"/>
    <param name="driver" value="$(var driver)"/>
    <param name="time_mode" value="$(var time_mode)"/>
    <param name="wait_for_nodes" value="ecms_controller,style_recognizer,hev_bag_record"/>
  </node>
</launch>
