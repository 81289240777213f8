<!-- fpc's tabletop world (MuJoCo 2.2). Robot base frame = world frame: +x forward (away from the
     robot), +y left, +z up; the table top is z = 0. The gripper is a Cartesian gantry: three slide
     joints and a yaw hinge driven by position servos, holding a parallel-jaw hand whose two
     fingers slide along the hand's y axis and grasp by friction. The body origin "hand" is the
     point between the fingertips. Objects: five free blocks of different sizes, two plates and a
     basket (mocap bodies, placed per episode), and a cabinet whose drawer slides along -x. -->
<mujoco model="fpc_tabletop">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" cone="elliptic" impratio="10" integrator="Euler"/>
  <size nconmax="200" njmax="600"/>
  <visual>
    <global offwidth="640" offheight="640" fovy="45"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <map znear="0.01" zfar="10"/>
  </visual>
  <default>
    <geom friction="1.2 0.02 0.002" condim="4" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    <default class="block">
      <geom type="box" density="400" condim="4"/>
    </default>
    <default class="static">
      <geom condim="3" friction="0.8 0.01 0.001"/>
    </default>
    <default class="finger">
      <geom type="box" friction="1.5 0.05 0.005" condim="4" rgba="0.2 0.2 0.22 1" solref="0.005 1"/>
    </default>
  </default>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.35 0.35 0.38" rgb2="0.3 0.3 0.33" width="64" height="64"/>
    <material name="floor" texture="floor" texrepeat="8 8"/>
    <material name="table" rgba="0.72 0.6 0.45 1"/>
    <material name="wood" rgba="0.55 0.38 0.24 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.4 -0.6 1.4" dir="0.1 0.4 -1" diffuse="0.55 0.55 0.55" specular="0.1 0.1 0.1" directional="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" material="floor" class="static"/>
    <geom name="table" type="box" pos="0.5 0 -0.025" size="0.35 0.42 0.025" material="table" class="static"/>
    <geom name="table_leg" type="box" pos="0.5 0 -0.4" size="0.05 0.05 0.35" material="wood" class="static"/>

    <camera name="image_0" pos="0.05 -0.28 0.58" xyaxes="0.528 -0.849 0 0.594 0.370 0.713" fovy="58"/>
    <camera name="side" pos="0.5 -0.9 0.45" xyaxes="1 0 0 0 0.45 0.89" fovy="50"/>

    <body name="hand" pos="0 0 0">
      <joint name="ee_x" type="slide" axis="1 0 0" damping="40" armature="0.2"/>
      <joint name="ee_y" type="slide" axis="0 1 0" damping="40" armature="0.2"/>
      <joint name="ee_z" type="slide" axis="0 0 1" damping="40" armature="0.2"/>
      <joint name="ee_yaw" type="hinge" axis="0 0 1" damping="2" armature="0.01"/>
      <geom name="palm" type="box" pos="0 0 0.085" size="0.022 0.065 0.012" rgba="0.25 0.27 0.3 1" mass="0.4"/>
      <geom name="wrist" type="cylinder" pos="0 0 0.13" size="0.018 0.035" rgba="0.5 0.52 0.55 1" mass="0.1"/>
      <camera name="wrist" pos="0 0 0.07" xyaxes="0 -1 0 1 0 0" fovy="85"/>
      <site name="hand" pos="0 0 0" size="0.004" rgba="1 0 1 0"/>
      <body name="finger_left" pos="0 0 0">
        <joint name="finger_left" type="slide" axis="0 1 0" range="-0.012 0.055" damping="5" armature="0.01"/>
        <geom name="finger_left" class="finger" pos="0 0.006 0.035" size="0.012 0.006 0.04" mass="0.05"/>
      </body>
      <body name="finger_right" pos="0 0 0">
        <joint name="finger_right" type="slide" axis="0 -1 0" range="-0.012 0.055" damping="5" armature="0.01"/>
        <geom name="finger_right" class="finger" pos="0 -0.006 0.035" size="0.012 0.006 0.04" mass="0.05"/>
      </body>
    </body>

    <body name="block0" pos="3.0 0.0 -0.73"><freejoint name="block0"/><geom name="block0" class="block" size="0.02 0.02 0.02"/></body>
    <body name="block1" pos="3.2 0.0 -0.73"><freejoint name="block1"/><geom name="block1" class="block" size="0.022 0.022 0.022"/></body>
    <body name="block2" pos="3.4 0.0 -0.73"><freejoint name="block2"/><geom name="block2" class="block" size="0.025 0.025 0.025"/></body>
    <body name="block3" pos="3.6 0.0 -0.73"><freejoint name="block3"/><geom name="block3" class="block" size="0.018 0.018 0.018"/></body>
    <body name="block4" pos="3.8 0.0 -0.73"><freejoint name="block4"/><geom name="block4" class="block" size="0.021 0.021 0.021"/></body>

    <body name="plate0" mocap="true" pos="3 1 -0.74"><geom name="plate0" type="cylinder" size="0.065 0.004" class="static"/></body>
    <body name="plate1" mocap="true" pos="3 1.3 -0.74"><geom name="plate1" type="cylinder" size="0.065 0.004" class="static"/></body>

    <body name="basket" mocap="true" pos="3 2 -0.75">
      <geom name="basket_floor" type="box" pos="0 0 0.004" size="0.075 0.075 0.004" class="static" rgba="0.45 0.3 0.15 1"/>
      <geom name="basket_wall_px" type="box" pos="0.071 0 0.035" size="0.004 0.075 0.035" class="static" rgba="0.5 0.33 0.17 1"/>
      <geom name="basket_wall_nx" type="box" pos="-0.071 0 0.035" size="0.004 0.075 0.035" class="static" rgba="0.5 0.33 0.17 1"/>
      <geom name="basket_wall_py" type="box" pos="0 0.071 0.035" size="0.075 0.004 0.035" class="static" rgba="0.5 0.33 0.17 1"/>
      <geom name="basket_wall_ny" type="box" pos="0 -0.071 0.035" size="0.075 0.004 0.035" class="static" rgba="0.5 0.33 0.17 1"/>
    </body>

    <!-- Cabinet: its front (facing the robot, -x) at the body origin's x; the drawer slides out along -x. -->
    <body name="cabinet" mocap="true" pos="3 3 -0.75">
      <geom name="cab_top" type="box" pos="0.11 0 0.155" size="0.11 0.13 0.01" material="wood" class="static"/>
      <geom name="cab_bottom" type="box" pos="0.11 0 0.005" size="0.11 0.13 0.005" material="wood" class="static"/>
      <geom name="cab_left" type="box" pos="0.11 0.125 0.08" size="0.11 0.005 0.07" material="wood" class="static"/>
      <geom name="cab_right" type="box" pos="0.11 -0.125 0.08" size="0.11 0.005 0.07" material="wood" class="static"/>
      <geom name="cab_back" type="box" pos="0.215 0 0.08" size="0.005 0.13 0.07" material="wood" class="static"/>
      <body name="drawer" pos="0 0 0.012">
        <joint name="drawer" type="slide" axis="-1 0 0" range="0 0.16" damping="8" frictionloss="0.3"/>
        <geom name="drawer_front" type="box" pos="0 0 0.055" size="0.008 0.118 0.055" rgba="0.8 0.75 0.65 1" class="static"/>
        <geom name="drawer_bottom" type="box" pos="0.1 0 0.004" size="0.1 0.115 0.004" rgba="0.75 0.7 0.6 1" class="static"/>
        <geom name="drawer_side_l" type="box" pos="0.1 0.112 0.035" size="0.1 0.004 0.035" rgba="0.75 0.7 0.6 1" class="static"/>
        <geom name="drawer_side_r" type="box" pos="0.1 -0.112 0.035" size="0.1 0.004 0.035" rgba="0.75 0.7 0.6 1" class="static"/>
        <geom name="drawer_back" type="box" pos="0.196 0 0.035" size="0.004 0.115 0.035" rgba="0.75 0.7 0.6 1" class="static"/>
        <geom name="handle_stem" type="box" pos="-0.02 0 0.06" size="0.012 0.008 0.008" rgba="0.3 0.3 0.32 1" class="static"/>
        <geom name="handle" type="box" pos="-0.045 0 0.06" size="0.014 0.016 0.016" rgba="0.15 0.15 0.17 1" friction="1.5 0.05 0.005" condim="4"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="ee_x" joint="ee_x" kp="1500" ctrlrange="0.1 0.9"/>
    <position name="ee_y" joint="ee_y" kp="1500" ctrlrange="-0.5 0.5"/>
    <position name="ee_z" joint="ee_z" kp="1500" ctrlrange="-0.3 0.5"/>
    <position name="ee_yaw" joint="ee_yaw" kp="30" ctrlrange="-3.2 3.2"/>
    <position name="finger_left" joint="finger_left" kp="300" ctrlrange="-0.012 0.055" forcerange="-12 12"/>
    <position name="finger_right" joint="finger_right" kp="300" ctrlrange="-0.012 0.055" forcerange="-12 12"/>
  </actuator>
</mujoco>
