<!-- Arena of the robots_nash demo: floor, lights, cameras and fast visual settings.

  robots_nash.scene.build_scene loads this file with mujoco.MjSpec.from_string, resizes the
  floor and re-aims both cameras to fit the scene, then attaches one robot.xml per agent.
  Units: metres, seconds, kilograms. z is up; the robots move in the plane z = const.
  Nothing here collides: the floor has contype = conaffinity = 0, so it never touches a robot.
-->
<mujoco model="robots_nash_arena">
  <compiler angle="radian" autolimits="true"/>
  <!-- Gravity off: the robots have no z degree of freedom, so it could not act anyway. -->
  <option timestep="0.01" integrator="RK4" gravity="0 0 0"/>

  <visual>
    <!-- offwidth/offheight cap the offscreen frame size: frames up to 1920x1080 (slides). -->
    <global offwidth="1920" offheight="1080" fovy="45"/>
    <!-- Multisampling and shadows dominate software-GL cost; keep tessellation low. -->
    <quality offsamples="0" shadowsize="0" numslices="16" numstacks="8" numquads="1"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.55 0.55 0.55" specular="0 0 0"/>
    <map znear="0.01" zfar="50"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.78" rgb2="0.12 0.14 0.18"
             width="32" height="256"/>
    <!-- A calm floor: one light tone with faint grid lines (the robots and markers stand out). -->
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.93 0.935 0.94" rgb2="0.93 0.935 0.94" mark="edge" markrgb="0.86 0.865 0.875"/>
    <!-- texuniform: one checker square is 1 / texrepeat metres (set by build_scene). -->
    <material name="floor" texture="grid" texuniform="true" texrepeat="1 1" reflectance="0"/>
    <material name="rail" rgba="0.35 0.37 0.40 1" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" type="directional" pos="0 0 10" dir="0 0 -1" castshadow="false"
           diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <geom name="floor" type="plane" size="1 1 0.1" material="floor" contype="0" conaffinity="0"
          group="0"/>
    <!-- Top-down orthographic camera: fovy is the visible height in metres. -->
    <camera name="top" projection="orthographic" fovy="2" pos="0 0 5"/>
    <!-- Perspective view from the -y side, looking down at the arena centre (orientation as a
         quat: build_scene overwrites it; an xyaxes here would take precedence over that). -->
    <camera name="persp" fovy="45" pos="0 -2 2" quat="0.9239 0.3827 0 0"/>
  </worldbody>
</mujoco>
