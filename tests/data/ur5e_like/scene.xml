<mujoco model="ur5e_like scene">
  <!-- The arm with a floor and a light, as public collections ship a scene beside each arm. -->
  <include file="ur5e_like.xml"/>

  <statistic center="0.3 0 0.4" extent="1"/>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
  </worldbody>
</mujoco>
