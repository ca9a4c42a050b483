<!-- Cart-pole for Quattro ROS. Parameters match quattro_ros/systems/cartpole.py:
     cart 1.0 kg on a frictionless rail, pole 0.1 kg, half-length 0.15 m, modelled as a
     uniform rod (inertia m*l^2/3 about its centre), theta = 0 upright, positive theta
     tips the pole toward +x. -->
<mujoco model="cartpole">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1"/>
    <geom name="rail" type="capsule" fromto="-3 0 0 3 0 0" size="0.01" rgba="0.5 0.5 0.5 1"
          contype="0" conaffinity="0"/>
    <body name="cart" pos="0 0 0">
      <joint name="cart_slider" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.001 0.001 0.001"/>
      <geom name="cart_box" type="box" size="0.1 0.05 0.03" rgba="0.2 0.4 0.8 1"
            contype="0" conaffinity="0"/>
      <body name="pole" pos="0 0 0">
        <joint name="pole_hinge" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0.15" mass="0.1" diaginertia="0.00075 0.00075 0.000001"/>
        <geom name="pole_rod" type="capsule" fromto="0 0 0 0 0 0.3" size="0.01"
              rgba="0.9 0.5 0.1 1" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="cart_force" joint="cart_slider" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
