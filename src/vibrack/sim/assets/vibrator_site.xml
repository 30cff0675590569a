<!--
  A concrete vibrator (tracked excavator-type machine with a vibration rack) at a dam
  pour block.  A template: vibrack.sim.model fills the placeholders from the scenario
  (dimensions, colours, light, cameras, distractors) and the rack geometry generated
  from vibrack.rack (RACK_GEOMETRY.md).  World frame: x east, y north, z up, metres.

  Kinematic chain (all hinges):
    base (tracks, fixed) -> upper [swing, z] -> boom [boom_pitch, -y] -> stick
    [stick_pitch, -y] -> mount [mount_pitch, -y: held level] -> rack [rack_rotate, z]
  The mount carries keypoints 1-2; the rack carries keypoints 3-10 and the rod tips.
  Contacts are disabled: the rods pass into the fresh concrete, nothing collides.
-->
<mujoco model="vibrack_site">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="$timestep" integrator="implicitfast">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="$offwidth" offheight="$offheight" fovy="45"/>
    <quality shadowsize="2048"/>
    <headlight ambient="$ambient $ambient $ambient" diffuse="$headlight_diffuse" specular="0 0 0"/>
    <map znear="0.02" zfar="200"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="$sky_rgb1" rgb2="$sky_rgb2" width="256" height="256"/>
    $ground_texture
    $concrete_texture
    $formwork_texture
    <texture name="lift_tex" type="2d" builtin="checker" rgb1="$lift_rgb" rgb2="$lift_rgb2" width="256" height="256"/>
    <material name="ground" texture="ground_tex" texrepeat="20 20" reflectance="0"/>
    <material name="concrete" texture="concrete_tex" texrepeat="8 8" reflectance="0"/>
    <material name="lift" texture="lift_tex" texrepeat="30 2" reflectance="0"/>
    $formwork_material
    <material name="machine" rgba="$machine_rgba" specular="$paint_specular" shininess="$paint_shininess"/>
    <material name="track" rgba="0.12 0.12 0.12 1"/>
    <material name="glass" rgba="0.25 0.35 0.4 1"/>
    <material name="rack" rgba="$rack_rgba" specular="$paint_specular" shininess="$paint_shininess"/>
    <material name="hose" rgba="0.06 0.06 0.06 1" specular="0.3" shininess="0.6"/>
    <material name="steel_bar" rgba="0.33 0.22 0.16 1"/>
    <material name="scaffold" rgba="0.6 0.62 0.64 1" specular="0.4"/>
    <material name="rod" rgba="$rod_rgba"/>
    <material name="mount" rgba="$mount_rgba"/>
    <material name="person" rgba="$person_rgba"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" density="2000"/>
    <site size="0.02" rgba="1 0 0 1" group="5"/>
    <joint damping="$joint_damping" armature="5"/>
  </default>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 50" dir="$sun_dir" diffuse="$sun_rgb" specular="0.1 0.1 0.1" castshadow="$sun_shadow"/>
    $look_world
    <geom name="ground" type="plane" size="200 200 0.1" pos="0 0 $ground_z" material="ground"/>

    <!-- the pour block: previous lift below, the fresh layer on top, formwork around -->
    <body name="block" pos="$block_x $block_y 0">
      <geom name="previous_lift" type="box" pos="0 0 $lift_z" size="$block_hx $block_hy $lift_hz" material="lift" group="2"/>
      <geom name="concrete_layer" type="box" pos="0 0 $layer_z" size="$block_hx $block_hy $layer_hz" material="concrete" group="2"/>
      $formwork
    </body>

    <camera name="overhead" pos="$overhead_pos" xyaxes="1 0 0 0 1 0" fovy="$overhead_fovy"/>

    <body name="base" pos="$base_x $base_y $base_z" euler="0 0 $base_yaw">
      <geom name="track_left" type="box" pos="0 1.3 0.45" size="2.4 0.45 0.45" material="track"/>
      <geom name="track_right" type="box" pos="0 -1.3 0.45" size="2.4 0.45 0.45" material="track"/>
      <geom name="carbody" type="box" pos="0 0 0.9" size="1.2 1.0 0.25" material="machine"/>
      <body name="upper" pos="0 0 1.15">
        <joint name="swing" type="hinge" axis="0 0 1"/>
        <geom name="house" type="box" pos="-0.9 -0.4 0.55" size="1.5 1.0 0.55" material="machine"/>
        <geom name="counterweight" type="box" pos="-2.3 0 0.6" size="0.4 1.3 0.5" material="machine"/>
        <body name="cab" pos="$cab_x $cab_y 0">
          <geom name="cab_box" type="box" pos="0 0 1.35" size="0.75 0.5 0.8" material="machine"/>
          <geom name="cab_glass" type="box" pos="0.76 0 1.5" size="0.01 0.45 0.5" material="glass"/>
          <camera name="cab" pos="$cam_pos" xyaxes="$cam_xyaxes" fovy="$cam_fovy"/>
          <site name="gnss_antenna" pos="-0.4 0 2.2" size="0.05"/>
        </body>
        <body name="boom" pos="$boom_foot_x 0 $boom_foot_z">
          <joint name="boom_pitch" type="hinge" axis="0 -1 0"/>
          <geom name="boom_beam" type="box" fromto="0 0 0 $boom_len 0 0" size="0.28 0.25" material="machine"/>
          <site name="boom_foot" pos="0 0 0"/>
          <body name="stick" pos="$boom_len 0 0">
            <joint name="stick_pitch" type="hinge" axis="0 -1 0"/>
            <geom name="stick_beam" type="box" fromto="0 0 0 $stick_len 0 0" size="0.2 0.18" material="machine"/>
            <site name="stick_foot" pos="0 0 0"/>
            <body name="mount" pos="$stick_len 0 0">
              <joint name="mount_pitch" type="hinge" axis="0 -1 0"/>
              <site name="stick_tip" pos="0 0 0"/>
              <!-- a plate across the arm, thin so both reference points show from the cab -->
              <geom name="mount_box" type="box" pos="0 0 $mount_box_z" size="0.04 $mount_half_width $mount_box_hz" material="mount"/>
              <geom name="mount_lug" type="box" pos="0 0 -0.03" size="0.15 0.12 0.05" material="mount"/>
              <frame name="mount_frame" euler="0 0 -1.5707963267948966">
                $mount_sites
              </frame>
              <body name="rack" pos="0 0 $rack_drop" euler="0 0 -1.5707963267948966">
                <joint name="rack_rotate" type="hinge" axis="0 0 1" range="$rotator_min $rotator_max"/>
                <geom name="rotator" type="cylinder" pos="0 0 $rotator_z" size="0.12 $rotator_hz" material="mount"/>
                $rack_geoms
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    $distractors
  </worldbody>

  <actuator>
    <motor name="swing_motor" joint="swing" gear="1" ctrllimited="false"/>
    <motor name="boom_motor" joint="boom_pitch" gear="1" ctrllimited="false"/>
    <motor name="stick_motor" joint="stick_pitch" gear="1" ctrllimited="false"/>
    <motor name="mount_motor" joint="mount_pitch" gear="1" ctrllimited="false"/>
    <motor name="rotator_motor" joint="rack_rotate" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
