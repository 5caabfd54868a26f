<mujoco model="helideck-conventional">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.80665" integrator="implicitfast">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"/>
    <site group="2" size="0.01"/>
  </default>
  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>
  <worldbody>
    <light name="key" pos="0.5 -0.5 3" dir="-0.15 0.15 -1" directional="true" diffuse="0.5 0.5 0.5"/>
    <body name="base">
      <geom name="base_plate" type="cylinder" size="0.55143 0.01" pos="0 0 -0.01" rgba="0.3 0.3 0.35 1"/>
      <body name="leg1_cylinder" pos="0.5013 0 0">
        <joint name="revolute1" type="hinge" axis="0 1 0" damping="0"/>
        <inertial pos="0 0 0.15" mass="1" diaginertia="0.0275 0.0275 0.0275"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.23155" size="0.03" mass="0"/>
        <body name="leg1_rod">
          <joint name="slide1" type="slide" axis="0 0 1" range="-0.15 0.15" solreflimit="0.005 1" damping="0"/>
          <inertial pos="0 0 0.6131" mass="0.5" diaginertia="1e-9 1e-9 1e-9"/>
          <geom type="capsule" fromto="0 0 0.208395 0 0 0.6131" size="0.018" mass="0" rgba="0.8 0.8 0.85 1"/>
          <site name="leg1_tip" pos="0 0 0.6131"/>
        </body>
      </body>
      <body name="leg2_cylinder" pos="-0.25065 -0.4341385349 0">
        <joint name="revolute2" type="hinge" axis="0.8660254038 -0.5 0" damping="0"/>
        <inertial pos="0 0 0.15" mass="1" diaginertia="0.0275 0.0275 0.0275"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.23155" size="0.03" mass="0"/>
        <body name="leg2_rod">
          <joint name="slide2" type="slide" axis="0 0 1" range="-0.15 0.15" solreflimit="0.005 1" damping="0"/>
          <inertial pos="0 0 0.6131" mass="0.5" diaginertia="1e-9 1e-9 1e-9"/>
          <geom type="capsule" fromto="0 0 0.208395 0 0 0.6131" size="0.018" mass="0" rgba="0.8 0.8 0.85 1"/>
          <site name="leg2_tip" pos="0 0 0.6131"/>
        </body>
      </body>
      <body name="leg3_cylinder" pos="-0.25065 0.4341385349 0">
        <joint name="revolute3" type="hinge" axis="-0.8660254038 -0.5 0" damping="0"/>
        <inertial pos="0 0 0.15" mass="1" diaginertia="0.0275 0.0275 0.0275"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.23155" size="0.03" mass="0"/>
        <body name="leg3_rod">
          <joint name="slide3" type="slide" axis="0 0 1" range="-0.15 0.15" solreflimit="0.005 1" damping="0"/>
          <inertial pos="0 0 0.6131" mass="0.5" diaginertia="1e-9 1e-9 1e-9"/>
          <geom type="capsule" fromto="0 0 0.208395 0 0 0.6131" size="0.018" mass="0" rgba="0.8 0.8 0.85 1"/>
          <site name="leg3_tip" pos="0 0 0.6131"/>
        </body>
      </body>
    </body>
    <body name="platform" pos="0 0 0.6131" quat="1 0 0 0">
      <freejoint name="platform_free"/>
      <inertial pos="0 0 0.01" mass="8.9" fullinertia="0.5594429269 0.5594429269 1.11829252 0 0 0"/>
      <geom name="deck" type="cylinder" size="0.5013 0.01" pos="0 0 0.01" mass="0" rgba="0.75 0.55 0.3 1"/>
      <site name="platform_b1" pos="0.5013 0 0"/>
      <site name="platform_b2" pos="-0.25065 -0.4341385349 0"/>
      <site name="platform_b3" pos="-0.25065 0.4341385349 0"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>
  <equality>
    <connect name="spherical1" site1="leg1_tip" site2="platform_b1" solref="0.002 1" solimp="0.99 0.999 0.001"/>
    <connect name="spherical2" site1="leg2_tip" site2="platform_b2" solref="0.002 1" solimp="0.99 0.999 0.001"/>
    <connect name="spherical3" site1="leg3_tip" site2="platform_b3" solref="0.002 1" solimp="0.99 0.999 0.001"/>
  </equality>
  <actuator>
    <motor name="act1" joint="slide1" gear="1"/>
    <motor name="act2" joint="slide2" gear="1"/>
    <motor name="act3" joint="slide3" gear="1"/>
  </actuator>
  <sensor>
    <jointpos name="extension1" joint="slide1"/>
    <jointpos name="extension2" joint="slide2"/>
    <jointpos name="extension3" joint="slide3"/>
    <jointvel name="speed1" joint="slide1"/>
    <jointvel name="speed2" joint="slide2"/>
    <jointvel name="speed3" joint="slide3"/>
    <actuatorfrc name="force1" actuator="act1"/>
    <actuatorfrc name="force2" actuator="act2"/>
    <actuatorfrc name="force3" actuator="act3"/>
    <accelerometer name="imu_acc" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
