<mujoco model="ur5e_like">
  <!--
  A six-joint arm laid out as public model collections ship a Universal Robots UR5e: position
  servos (affine `general` actuators) with forcerange, meshes under assets/, default classes
  and a "home" keyframe. Written here for tests/test_convert.py, not copied from any collection.

  Figures (Universal Robots, "DH parameters for calculations of kinematics and dynamics",
  UR5e row; and the UR5e technical specification):
  - link lengths: d1 = 0.1625 m (base to shoulder), a2 = 0.425 (upper arm), a3 = 0.3922
    (forearm), d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m (the wrist offsets); the lateral
    shoulder and elbow offsets are folded into d4, as the DH table does;
  - link masses 3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg;
  - centres of mass: UR's offsets along each link (0.2125 m on the upper arm, 0.15 m on the
    forearm, 0.01634 m on the wrists);
  - joint torque limits: 150 N m for the three large joints (UR's size 3 joint), 28 N m for
    the wrist (size 1), as the servos' forcerange;
  - joint ranges +-2 pi, the elbow +-pi (as public models keep the elbow clear of the base).
  Not published, and round figures of ours: the inertias (uniform rods and cylinders of the
  link's length), armature 0.1 kg m^2 and damping 1 N m s/rad on every joint, the servo gains
  (kp 2000 and 500 N m/rad, kv 400 and 100 N m s/rad), the capsules and boxes.
  -->
  <compiler angle="radian" meshdir="assets" texturedir="assets" autolimits="true"/>
  <option integrator="implicitfast"/>

  <default>
    <default class="ur5e">
      <material specular="0.5" shininess="0.25"/>
      <joint axis="0 1 0" range="-6.28319 6.28319" armature="0.1" damping="1"/>
      <general gaintype="fixed" biastype="affine" ctrlrange="-6.2831 6.2831" gainprm="2000"
        biasprm="0 -2000 -400" forcerange="-150 150"/>
      <default class="size3">
        <default class="size3_limited">
          <joint range="-3.1415 3.1415"/>
          <general ctrlrange="-3.1415 3.1415"/>
        </default>
      </default>
      <default class="size1">
        <general gainprm="500" biasprm="0 -500 -100" forcerange="-28 28"/>
      </default>
      <default class="visual">
        <geom type="mesh" contype="0" conaffinity="0" group="2" mass="0"/>
      </default>
      <default class="collision">
        <geom type="capsule" group="3" mass="0"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="checker" type="2d" file="checker.png"/>
    <material name="base_mat" class="ur5e" texture="checker"/>
    <material name="grey" class="ur5e" rgba="0.6 0.6 0.6 1"/>
    <mesh file="base.obj"/>
    <mesh file="shoulder.obj"/>
    <mesh file="upperarm.obj"/>
    <mesh file="forearm.obj"/>
    <mesh file="wrist1.obj"/>
    <mesh file="wrist2.obj"/>
    <mesh file="wrist3.obj"/>
  </asset>

  <worldbody>
    <body name="base" childclass="ur5e">
      <inertial mass="4" pos="0 0 0.04" diaginertia="0.0061 0.0061 0.0113"/>
      <geom mesh="base" material="base_mat" class="visual"/>
      <body name="shoulder_link" pos="0 0 0.1625">
        <inertial mass="3.761" pos="0 0 -0.02561" diaginertia="0.0103 0.0103 0.0067"/>
        <joint name="shoulder_pan_joint" class="size3" axis="0 0 1"/>
        <geom mesh="shoulder" material="grey" class="visual"/>
        <geom class="collision" size="0.06 0.06" pos="0 0 -0.04"/>
        <body name="upper_arm_link">
          <inertial mass="8.058" pos="0.2125 0 0" diaginertia="0.0101 0.1213 0.1213"/>
          <joint name="shoulder_lift_joint" class="size3"/>
          <geom mesh="upperarm" material="grey" class="visual" euler="0 1.5708 0"/>
          <geom class="collision" size="0.05 0.2" pos="0.2125 0 0" euler="0 1.5708 0"/>
          <body name="forearm_link" pos="0.425 0 0">
            <inertial mass="2.846" pos="0.15 0 0" diaginertia="0.0036 0.0365 0.0365"/>
            <joint name="elbow_joint" class="size3_limited"/>
            <geom mesh="forearm" material="grey" class="visual" euler="0 1.5708 0"/>
            <geom class="collision" size="0.04 0.19" pos="0.196 0 0" euler="0 1.5708 0"/>
            <body name="wrist_1_link" pos="0.3922 0 0">
              <inertial mass="1.37" pos="0 0.01634 0" diaginertia="0.0017 0.0011 0.0017"/>
              <joint name="wrist_1_joint" class="size1"/>
              <geom mesh="wrist1" material="grey" class="visual"/>
              <body name="wrist_2_link" pos="0 0.1333 0">
                <inertial mass="1.3" pos="0 0 -0.01634" diaginertia="0.0016 0.0016 0.001"/>
                <joint name="wrist_2_joint" class="size1" axis="0 0 1"/>
                <geom mesh="wrist2" material="grey" class="visual"/>
                <body name="wrist_3_link" pos="0 0 -0.0997">
                  <inertial mass="0.365" pos="0 0.0984 0" diaginertia="0.00025 0.0004 0.00025"/>
                  <joint name="wrist_3_joint" class="size1"/>
                  <geom mesh="wrist3" material="grey" class="visual" pos="0 0.09 0"/>
                  <site name="attachment_site" pos="0 0.0996 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general class="size3" name="shoulder_pan" joint="shoulder_pan_joint"/>
    <general class="size3" name="shoulder_lift" joint="shoulder_lift_joint"/>
    <general class="size3_limited" name="elbow" joint="elbow_joint"/>
    <general class="size1" name="wrist_1" joint="wrist_1_joint"/>
    <general class="size1" name="wrist_2" joint="wrist_2_joint"/>
    <general class="size1" name="wrist_3" joint="wrist_3_joint"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="-1.5708 -1.5708 1.5708 -1.5708 -1.5708 0"
      ctrl="-1.5708 -1.5708 1.5708 -1.5708 -1.5708 0"/>
  </keyframe>
</mujoco>
