<mujoco model="rss_bha scene">
  <!-- The default BHA model (bha.xml, generated from the default scenario) with a viewing setup.
       World frame is NED: x north, y east, z down; gravity is +z. -->
  <include file="bha.xml"/>
  <statistic center="0 0 0" extent="3"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>
  <worldbody>
    <light name="side" pos="2 2 -2" dir="-1 -1 1" diffuse="0.5 0.5 0.5"/>
  </worldbody>
</mujoco>
