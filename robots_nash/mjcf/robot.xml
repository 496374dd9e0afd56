<!-- One point-mass robot of the robots_nash demo (template, attached once per agent).

  robots_nash.scene.build_scene attaches this with prefix "robot_<i>_" and renames the body
  to "robot_<i>", so the elements become robot_<i>, robot_<i>_x, robot_<i>_y (slide joints),
  robot_<i>_geom, robot_<i>_site, robot_<i>_ax, robot_<i>_ay (motors). It then sets the
  geom size / mass / colour, the motor gear (= mass * scale, so ctrl = u gives
  qacc = scale * u exactly), the realism knobs, and deletes the y joint/motor when dim = 1.
  The mass sits on the geom (explicit body inertia is dropped by MjSpec.to_xml).
-->
<mujoco model="robots_nash_robot">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="body" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0" damping="0" frictionloss="0" armature="0"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0" frictionloss="0" armature="0"/>
      <geom name="geom" type="sphere" size="0.05" mass="1" rgba="0.12 0.47 0.71 1"
            contype="0" conaffinity="0" friction="0 0 0" condim="1"/>
      <site name="site" type="sphere" size="0.01" rgba="1 1 1 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="ax" joint="x" gear="1"/>
    <motor name="ay" joint="y" gear="1"/>
  </actuator>
</mujoco>
