<!-- ROBOTIS TurtleBot3 Burger: two Dynamixel XL430-W250 wheels and a ball castor, from ROBOTIS' published
     values (turtlebot3_description's URDF, turtlebot3_bringup's burger.yaml, the e-Manual); every value, its
     source and what is assumed: docs/robots/turtlebot3_burger.md. Naming convention: mjcf/README.md.
     Chassis frame: the axle midpoint, at the wheel radius above the floor (URDF base_link is 0.023 m below). -->
<mujoco model="turtlebot3_burger">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.001"/>

  <default>
    <default class="turtlebot3">
      <geom friction="1.0 0.005 0.0001"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" solref="0.004 1"/>
      </default>
      <default class="wheel">
        <!-- armature: the geared motor's reflected rotor inertia (not published; assumed, see the model card) -->
        <joint type="hinge" axis="0 1 0" damping="0.0001" armature="0.001"/>
        <!-- XL430-W250 at 11.1 V as a DC motor: torque kv (target - speed), at most the stall torque 1.4 N m;
             kv = stall torque / no-load speed (1.4 / 5.969), targets up to the no-load speed 57 rpm -->
        <velocity kv="0.2345" ctrlrange="-5.969 5.969" forcerange="-1.4 1.4"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="plate" rgba="0.25 0.25 0.25 1"/>
    <material name="tyre" rgba="0.12 0.12 0.12 1"/>
    <material name="lidar" rgba="0.15 0.15 0.15 1"/>
    <material name="hub" rgba="0.75 0.75 0.75 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.033" childclass="turtlebot3">
      <freejoint name="root"/>
      <!-- base_link (0.8257 kg, at the centre of its collision box), LDS lidar (0.114 kg) and castor
           (0.005 kg) in one rigid body; inertia about their common centre of mass (products < 1% dropped) -->
      <inertial pos="-0.032259 0 0.058917" mass="0.944735" diaginertia="0.0033874 0.0033062 0.0021908"/>
      <geom name="chassis_visual" class="visual" type="box" size="0.07 0.07 0.0715" pos="-0.032 0 0.047"
        material="plate"/>
      <geom name="chassis_collision" class="collision" type="box" size="0.07 0.07 0.0715" pos="-0.032 0 0.047"
        contype="0" conaffinity="0"/>
      <geom name="lidar_visual" class="visual" type="cylinder" size="0.055 0.01575" pos="-0.017 0 0.1425"
        material="lidar"/>
      <geom name="heading_visual" class="visual" type="box" size="0.02 0.008 0.003" pos="0.02 0 0.12"
        rgba="1 0.6 0.1 1"/>
      <!-- ball castor: frictionless (condim 1), touching the floor at the URDF's caster_back_joint -->
      <geom name="castor_collision" type="sphere" size="0.006" pos="-0.081 0 -0.027" condim="1" priority="1"
        solref="0.004 1" group="3"/>
      <geom name="castor_visual" class="visual" type="sphere" size="0.006" pos="-0.081 0 -0.027" material="hub"/>
      <body name="left_wheel" pos="0 0.08 0">
        <joint name="left_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.0284989" diaginertia="0.000011175580 0.000020712558 0.000011192413"/>
        <geom name="left_wheel_visual" class="visual" type="cylinder" size="0.033 0.009"
          quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="left_wheel_collision" class="collision" type="sphere" size="0.033" mass="0" priority="2"/>
      </body>
      <body name="right_wheel" pos="0 -0.08 0">
        <joint name="right_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.0284989" diaginertia="0.000011175580 0.000020712558 0.000011192413"/>
        <geom name="right_wheel_visual" class="visual" type="cylinder" size="0.033 0.009"
          quat="0.7071068 0.7071068 0 0" material="tyre"/>
        <geom name="right_wheel_collision" class="collision" type="sphere" size="0.033" mass="0" priority="2"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="wheel"/>
    <velocity name="right_wheel" joint="right_wheel" class="wheel"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.033 1 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
