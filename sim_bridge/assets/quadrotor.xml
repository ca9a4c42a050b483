<!-- A Skydio-X2-like quadrotor for Quattro ROS. quattro_ros/systems/quadrotor.py reads
     the mass, inertia, rotor sites and yaw coefficient from this file, so the MPC's
     model and the simulated plant agree. Rotors sit at (+-0.14, +-0.18) m; each pushes
     0..13 N along body z and gives a yaw torque of +-0.0201 N*m per N. -->
<mujoco model="quadrotor">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81" density="0" viscosity="0"/>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 3 0.05" rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>
    <body name="x2" pos="0 0 0.5">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.325" diaginertia="0.0366 0.0254 0.0566"/>
      <geom name="hull" type="box" size="0.09 0.05 0.03" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
      <geom name="arm13" type="capsule" fromto="-0.14 -0.18 0 0.14 0.18 0" size="0.008" contype="0" conaffinity="0"/>
      <geom name="arm24" type="capsule" fromto="-0.14 0.18 0 0.14 -0.18 0" size="0.008" contype="0" conaffinity="0"/>
      <site name="rotor1" pos="-0.14 -0.18 0" size="0.05 0.005" type="cylinder" rgba="0.9 0.2 0.2 0.5"/>
      <site name="rotor2" pos="-0.14 0.18 0" size="0.05 0.005" type="cylinder" rgba="0.2 0.9 0.2 0.5"/>
      <site name="rotor3" pos="0.14 0.18 0" size="0.05 0.005" type="cylinder" rgba="0.9 0.2 0.2 0.5"/>
      <site name="rotor4" pos="0.14 -0.18 0" size="0.05 0.005" type="cylinder" rgba="0.2 0.9 0.2 0.5"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust1" site="rotor1" gear="0 0 1 0 0 -0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <general name="thrust2" site="rotor2" gear="0 0 1 0 0 0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <general name="thrust3" site="rotor3" gear="0 0 1 0 0 -0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <general name="thrust4" site="rotor4" gear="0 0 1 0 0 0.0201" ctrllimited="true" ctrlrange="0 13"/>
  </actuator>
</mujoco>
