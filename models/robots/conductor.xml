<!-- The default conducting robot: two arms of four joints (shoulder pitch, shoulder roll,
     upper-arm yaw, elbow) and a two-joint head, ten servos.
     Frame: x forward (toward the audience and the camera), y to the robot's left, z up; the
     torso is fixed. At zero every arm hangs straight down; positive angles raise the arm
     forward (shoulder pitch), outward (shoulder roll), turn it inward (upper-arm yaw), bend the
     elbow forward, turn the head to the robot's left (pan) and tilt it down (tilt).
     Servos: DYNAMIXEL XM430-W210 (3.0 N·m stall at 12 V, forcerange; no-load 77 rpm, of which
     80 % is the speed limit in <custom>). Masses and inertias: 82 g servos, aluminium links.
     Joint dynamics: the gearbox's viscous damping and dry friction, and the rotor's inertia
     through the 212.6:1 gear (armature); the motor's back-EMF damping is the simulator's servo
     model, not the description's. Step 1 ms (the simulator's physics rate). -->
<mujoco model="conductor">
  <compiler angle="radian"/>
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="torso" pos="0 0 0">
      <inertial pos="0 0 0.2" mass="1.5" diaginertia="0.0228 0.03125 0.0141"/>
      <geom type="box" pos="0 0 0.2" size="0.05 0.12 0.2" rgba="0.3 0.3 0.35 1"/>
    <body name="right_shoulder" pos="0 -0.15 0.40">
      <joint name="right_shoulder_pitch" axis="0 -1 0" range="-1.0472 3.1416" damping="0.02" frictionloss="0.03" armature="0.002"/>
      <inertial pos="0 0 0" mass="0.082" diaginertia="2.3e-5 2.3e-5 2.3e-5"/>
      <geom type="box" size="0.017 0.023 0.014" rgba="0.2 0.2 0.2 1"/>
      <body name="right_upper_arm">
        <joint name="right_shoulder_roll" axis="-1 0 0" range="-0.3491 2.0944" damping="0.02" frictionloss="0.03" armature="0.002"/>
          <joint name="right_upper_arm_yaw" axis="0 0 1" range="-1.5708 1.5708" damping="0.02" frictionloss="0.03" armature="0.002"/>
        <inertial pos="0 0 -0.085" mass="0.20" diaginertia="4.82e-4 4.82e-4 6.25e-5"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.17" size="0.025" rgba="0.8 0.8 0.85 1"/>
        <body name="right_forearm" pos="0 0 -0.17">
          <joint name="right_elbow" axis="0 -1 0" range="0 2.3562" damping="0.02" frictionloss="0.03" armature="0.002"/>
          <inertial pos="0 0 -0.08" mass="0.15" diaginertia="3.2e-4 3.2e-4 3.0e-5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.02" rgba="0.8 0.8 0.85 1"/>
          <site name="right_wrist" pos="0 0 -0.16" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="left_shoulder" pos="0 0.15 0.40">
      <joint name="left_shoulder_pitch" axis="0 -1 0" range="-1.0472 3.1416" damping="0.02" frictionloss="0.03" armature="0.002"/>
      <inertial pos="0 0 0" mass="0.082" diaginertia="2.3e-5 2.3e-5 2.3e-5"/>
      <geom type="box" size="0.017 0.023 0.014" rgba="0.2 0.2 0.2 1"/>
      <body name="left_upper_arm">
        <joint name="left_shoulder_roll" axis="1 0 0" range="-0.3491 2.0944" damping="0.02" frictionloss="0.03" armature="0.002"/>
          <joint name="left_upper_arm_yaw" axis="0 0 1" range="-1.5708 1.5708" damping="0.02" frictionloss="0.03" armature="0.002"/>
        <inertial pos="0 0 -0.085" mass="0.20" diaginertia="4.82e-4 4.82e-4 6.25e-5"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.17" size="0.025" rgba="0.8 0.8 0.85 1"/>
        <body name="left_forearm" pos="0 0 -0.17">
          <joint name="left_elbow" axis="0 -1 0" range="0 2.3562" damping="0.02" frictionloss="0.03" armature="0.002"/>
          <inertial pos="0 0 -0.08" mass="0.15" diaginertia="3.2e-4 3.2e-4 3.0e-5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.02" rgba="0.8 0.8 0.85 1"/>
          <site name="left_wrist" pos="0 0 -0.16" size="0.01"/>
        </body>
      </body>
    </body>
      <body name="neck" pos="0 0 0.48">
        <joint name="head_pan" axis="0 0 1" range="-1.3963 1.3963" damping="0.02" frictionloss="0.03" armature="0.002"/>
        <inertial pos="0 0 0" mass="0.082" diaginertia="2.3e-5 2.3e-5 2.3e-5"/>
        <body name="head" pos="0 0 0.04">
          <joint name="head_tilt" axis="0 1 0" range="-0.5236 0.6981" damping="0.02" frictionloss="0.03" armature="0.002"/>
          <inertial pos="0.02 0 0.05" mass="0.30" diaginertia="4.32e-4 4.32e-4 4.32e-4"/>
          <geom type="sphere" pos="0.02 0 0.05" size="0.06" rgba="0.9 0.9 0.9 1"/>
          <site name="nose" pos="0.08 0 0.05" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch" kp="20" forcerange="-3 3"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll" kp="20" forcerange="-3 3"/>
    <position name="right_upper_arm_yaw" joint="right_upper_arm_yaw" kp="20" forcerange="-3 3"/>
    <position name="right_elbow" joint="right_elbow" kp="20" forcerange="-3 3"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch" kp="20" forcerange="-3 3"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll" kp="20" forcerange="-3 3"/>
    <position name="left_upper_arm_yaw" joint="left_upper_arm_yaw" kp="20" forcerange="-3 3"/>
    <position name="left_elbow" joint="left_elbow" kp="20" forcerange="-3 3"/>
    <position name="head_pan" joint="head_pan" kp="20" forcerange="-3 3"/>
    <position name="head_tilt" joint="head_tilt" kp="20" forcerange="-3 3"/>
  </actuator>
  <custom>
    <numeric name="max_velocity:right_shoulder_pitch" data="6.45"/>
    <numeric name="max_velocity:right_shoulder_roll" data="6.45"/>
    <numeric name="max_velocity:right_upper_arm_yaw" data="6.45"/>
    <numeric name="max_velocity:right_elbow" data="6.45"/>
    <numeric name="max_velocity:left_shoulder_pitch" data="6.45"/>
    <numeric name="max_velocity:left_shoulder_roll" data="6.45"/>
    <numeric name="max_velocity:left_upper_arm_yaw" data="6.45"/>
    <numeric name="max_velocity:left_elbow" data="6.45"/>
    <numeric name="max_velocity:head_pan" data="6.45"/>
    <numeric name="max_velocity:head_tilt" data="6.45"/>
  </custom>
</mujoco>
