<!-- Single-joint arm of the paper's section V (eq. 30): a uniform rod of length 2l
     pivoting at one end about a horizontal axis. See models/README.md for where
     each number comes from. -->
<mujoco model="arm">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" gravity="0 0 -9.8" integrator="Euler"/>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 -1 0" damping="4" armature="0" frictionloss="0"/>
      <geom type="capsule" size="0.03" contype="0" conaffinity="0" rgba="0.85 0.45 0.1 1"/>
      <motor gear="1" ctrlrange="-11 11"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 1">
      <geom name="pivot" class="arm" type="cylinder" size="0.05 0.04" euler="1.5707963267948966 0 0"
            rgba="0.3 0.3 0.35 1" mass="0"/>
      <body name="link">
        <joint name="shoulder" class="arm"/>
        <!-- m = 2 kg at l = 0.4 m; the inertia about the centre of mass is m (2l)^2 / 12
             = 0.1066667 kg m^2 about the two axes normal to the rod, so that the
             inertia about the hinge is 4/3 m l^2 = 0.4266667 kg m^2. -->
        <inertial pos="0.4 0 0" mass="2" diaginertia="0.0001 0.10666666666666667 0.10666666666666667"/>
        <geom name="rod" class="arm" fromto="0 0 0 0.8 0 0" mass="0"/>
        <site name="tip" pos="0.8 0 0" size="0.02"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_motor" class="arm" joint="shoulder"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0.15707963267948966"/>
  </keyframe>
</mujoco>
