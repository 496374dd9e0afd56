<!-- Template of one point-mass robot of the robots_nash demo.

  robots_nash.physics.scene.build_scene edits this template once (geom radius / mass, motor gear,
  realism knobs; drops the y joint and motor when dim = 1), then attaches a copy per agent
  with the name prefix "robot_<i>_" and renames the body to "robot_<i>". The elements are
  then robot_<i> (body), robot_<i>_x / robot_<i>_y (slide joints), robot_<i>_geom,
  robot_<i>_site, robot_<i>_ax / robot_<i>_ay (motors).

  Dynamics: the body has only the slide joints, so its dof mass is exactly the geom mass m and
  a motor with gear = m * scale makes ctrl = u give qacc = scale * u (metres / s^2).
  Gravity (z) cannot act: there is no z degree of freedom. The mass sits on the geom because
  an explicit body inertial is dropped by MjSpec.to_xml. condim = 1: if robot-robot contacts
  are enabled they are frictionless, so they only push along the line between the centres.
-->
<mujoco model="robots_nash_robot">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="body" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0" damping="0" frictionloss="0" armature="0"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0" frictionloss="0" armature="0"/>
      <geom name="geom" type="sphere" size="0.05" mass="1" rgba="0.12 0.47 0.71 1"
            contype="0" conaffinity="0" condim="1" friction="0 0 0" group="0"/>
      <site name="site" type="sphere" size="0.01" rgba="1 1 1 1" group="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="ax" joint="x" gear="1"/>
    <motor name="ay" joint="y" gear="1"/>
  </actuator>
</mujoco>
