<mujoco model="chain_8">
  <!-- Written by sim_bridge/chain_mjcf.py: 8 links hanging from a pivot, a motor on each hinge. -->
  <option timestep="0.01" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.02" armature="0.002"/>
    <geom type="capsule" size="0.02"/>
  </default>
  <worldbody>
    <body name="link0" pos="0 0 1.8">
      <joint name="hinge0"/>
      <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
      <body name="link1" pos="0 0 -0.2">
        <joint name="hinge1"/>
        <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
        <body name="link2" pos="0 0 -0.2">
          <joint name="hinge2"/>
          <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
          <body name="link3" pos="0 0 -0.2">
            <joint name="hinge3"/>
            <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
            <body name="link4" pos="0 0 -0.2">
              <joint name="hinge4"/>
              <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
              <body name="link5" pos="0 0 -0.2">
                <joint name="hinge5"/>
                <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
                <body name="link6" pos="0 0 -0.2">
                  <joint name="hinge6"/>
                  <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
                  <body name="link7" pos="0 0 -0.2">
                    <joint name="hinge7"/>
                    <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
                    <site name="tip" pos="0 0 -0.2"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor0" joint="hinge0" gear="9.4176" ctrlrange="-1 1"/>
    <motor name="motor1" joint="hinge1" gear="7.21035" ctrlrange="-1 1"/>
    <motor name="motor2" joint="hinge2" gear="5.2974" ctrlrange="-1 1"/>
    <motor name="motor3" joint="hinge3" gear="3.67875" ctrlrange="-1 1"/>
    <motor name="motor4" joint="hinge4" gear="2.3544" ctrlrange="-1 1"/>
    <motor name="motor5" joint="hinge5" gear="1.32435" ctrlrange="-1 1"/>
    <motor name="motor6" joint="hinge6" gear="0.5886" ctrlrange="-1 1"/>
    <motor name="motor7" joint="hinge7" gear="0.14715" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
</mujoco>
