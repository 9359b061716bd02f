<!-- A two-wheel differential-drive robot with a ball castor. Parameters: see README.md (model card)
     and nlmpc_mj/robot.py, their single source of truth in Python; tests check one against the other. -->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.001"/>

  <default>
    <default class="diffdrive">
      <geom friction="1.0 0.005 0.0001"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" solref="0.004 1"/>
      </default>
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" damping="0.0001" armature="0.00001"/>
        <velocity kv="0.1" ctrlrange="-70 70" forcerange="-0.15 0.15"/>
      </default>
      <default class="castor">
        <!-- condim 1: a frictionless ball that glides in every direction -->
        <geom type="sphere" size="0.0175" condim="1" priority="1" solref="0.004 1" group="3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body" rgba="0.2 0.45 0.8 1"/>
    <material name="tyre" rgba="0.12 0.12 0.12 1"/>
    <material name="hub" rgba="0.75 0.75 0.75 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.035" childclass="diffdrive">
      <freejoint name="root"/>
      <!-- mass and inertia of a 0.20 x 0.16 x 0.05 m box of 1.5 kg, centre of mass 5 cm behind the axle, at axle height -->
      <inertial pos="-0.035 0 0" mass="1.5" diaginertia="0.003512 0.005312 0.008"/>
      <geom name="chassis_visual" class="visual" type="box" size="0.1 0.08 0.025" pos="-0.04 0 0.005" material="body"/>
      <geom name="chassis_collision" class="collision" type="box" size="0.1 0.08 0.025" pos="-0.04 0 0.005" contype="0" conaffinity="0"/>
      <geom name="heading_visual" class="visual" type="box" size="0.03 0.01 0.003" pos="0.03 0 0.032" rgba="1 0.6 0.1 1"/>
      <geom name="castor_collision" class="castor" pos="-0.1 0 -0.0175" material="hub"/>
      <geom name="castor_visual" class="visual" type="sphere" size="0.0175" pos="-0.1 0 -0.0175" material="hub"/>
      <body name="left_wheel" pos="0 0.075 0">
        <joint name="left_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.0000340 0.0000613 0.0000340"/>
        <geom name="left_wheel_visual" class="visual" type="cylinder" size="0.035 0.01" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="left_hub_visual" class="visual" type="cylinder" size="0.012 0.0105" quat="0.7071068 0.7071068 0 0" material="hub"/>
        <geom name="left_wheel_collision" class="collision" type="sphere" size="0.035" mass="0" priority="2"/>
      </body>
      <body name="right_wheel" pos="0 -0.075 0">
        <joint name="right_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.0000340 0.0000613 0.0000340"/>
        <geom name="right_wheel_visual" class="visual" type="cylinder" size="0.035 0.01" quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="right_hub_visual" class="visual" type="cylinder" size="0.012 0.0105" quat="0.7071068 0.7071068 0 0" material="hub"/>
        <geom name="right_wheel_collision" class="collision" type="sphere" size="0.035" mass="0" priority="2"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="wheel"/>
    <velocity name="right_wheel" joint="right_wheel" class="wheel"/>
  </actuator>

  <sensor>
    <framepos name="chassis_pos" objtype="body" objname="chassis"/>
    <framequat name="chassis_quat" objtype="body" objname="chassis"/>
    <jointvel name="left_wheel_speed" joint="left_wheel"/>
    <jointvel name="right_wheel_speed" joint="right_wheel"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.035 1 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
