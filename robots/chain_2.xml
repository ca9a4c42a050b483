<mujoco model="chain_2">
  <!-- Written by sim_bridge/chain_mjcf.py: 2 links hanging from a pivot, a motor on each hinge. -->
  <option timestep="0.01" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.02" armature="0.002"/>
    <geom type="capsule" size="0.02"/>
  </default>
  <worldbody>
    <body name="link0" pos="0 0 0.6">
      <joint name="hinge0"/>
      <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
      <body name="link1" pos="0 0 -0.2">
        <joint name="hinge1"/>
        <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
        <site name="tip" pos="0 0 -0.2"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor0" joint="hinge0" gear="0.5886" ctrlrange="-1 1"/>
    <motor name="motor1" joint="hinge1" gear="0.14715" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
</mujoco>
