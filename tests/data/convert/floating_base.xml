<mujoco model="floating_base">
  <!-- Two driven hinges (an intvelocity servo, a position servo with a time constant) between
  parts to weld: a free base, a ball-jointed wrist and a hinge no actuator drives. Made up
  for tests/test_convert.py. -->
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 0.5">
      <freejoint name="float"/>
      <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
      <body name="l1">
        <joint name="j1" axis="0 1 0" range="-2 2" damping="0.5"/>
        <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <body name="l2" pos="0.4 0 0">
          <joint name="j2" axis="0 1 0" range="-2 2"/>
          <inertial pos="0.2 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
          <body name="wrist" pos="0.4 0 0">
            <joint name="ball" type="ball"/>
            <inertial pos="0.05 0 0" mass="0.2" diaginertia="0.001 0.001 0.001"/>
            <body name="passive" pos="0.1 0 0">
              <joint name="free_hinge" axis="0 0 1"/>
              <inertial pos="0.05 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <intvelocity name="a1" joint="j1" kp="100" actrange="-2 2" forcerange="-30 30"/>
    <position name="a2" joint="j2" kp="50" timeconst="0.05" forcerange="-10 10"/>
  </actuator>
  <keyframe><key name="home" qpos="0.1 0.2 0.6 0.9238795 0 0.3826834 0  0.3 -0.4  0.7071068 0.7071068 0 0  0.5" act="0.3 0.1"/></keyframe>
</mujoco>
