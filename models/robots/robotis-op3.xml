<!-- ROBOTIS OP3, from MuJoCo Menagerie (google-deepmind/mujoco_menagerie, robotis_op3/op3.xml at
     cfa1c99ab03c51e23f48409b7bbb360c02ed8ef5), Copyright its authors, Apache License 2.0
     (robotis-op3.LICENSE beside this file).
     Changed by the conductor project: the mesh assets and mesh geoms are removed (as
     ../shared/robots/strip_meshes.py does), every joint has a range, and <custom> gives each
     joint's speed limit. The ranges are ROBOTIS' motion ranges of the OP3's joints
     (ROBOTIS-JAPAN-GIT/robotis-japan-support, robotis-op3/joints_op3.md) turned to this model's
     joint signs: shoulder pitch ±179°, right shoulder roll −120° (arm down) … +100° (up), left
     −100° … +120°, elbows ±135°, head pan ±135°, head tilt −135° (bowed) … +90° (up); the legs
     the narrower side of each range both ways (hip yaw and roll ±45°, hip and ankle pitch ±28°,
     knee ±135°, ankle roll ±80°), since conducting only holds them. Speed limits: 80 % of the
     XM430-W350's 46 rpm no-load speed. Joint dynamics as the bundled robots model them: the
     gearbox's damping (0.02) and friction (Menagerie's 0.03 N·m) and the rotor's inertia through
     the 353.5:1 gear (0.0056 kg·m²), where Menagerie's damping 1.084 and armature 0.045 stand for
     the whole servo, whose motor conductor's simulator models itself. Joint angle 0 is the
     servo's position 2048. -->
<mujoco model="robotis_op3">
  <compiler angle="radian" meshdir="assets" autolimits="true" />

  <asset>
    <material name="black" rgba="0.2 0.2 0.2 1" />
  </asset>

  <default>
    <mesh scale="0.001 0.001 0.001" />
    <geom type="mesh" solref=".004 1" />
    <joint damping="0.02" armature="0.0056" frictionloss="0.03" />
    <site group="5" type="sphere" />
    <position kp="21.1" ctrlrange="-3.141592 3.141592" forcerange="-5 5" />
    <default class="collision">
      <geom group="3" />
      <default class="foot">
        <geom mass="0" type="box" />
      </default>
    </default>
    <default class="visual">
      <geom material="black" contype="0" conaffinity="0" group="2" />
    </default>
  </default>

  <worldbody>
    <light mode="targetbodycom" target="body_link" pos="4 0 1" />
    <body name="body_link" pos="0 0 0.3">
      <inertial pos="-0.01501 0.00013 0.06582" quat="0.704708 0.704003 0.0667707 -0.0575246" mass="1.34928" diaginertia="0.00341264 0.00316574 0.00296931" />
      <freejoint />
      <site name="torso" />
      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <inertial pos="0.00233 0 0.00823" quat="0.663575 0.663575 0.244272 -0.244272" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06" />
        <joint name="head_pan" range="-2.3562 2.3562" axis="0 0 1" />
        <body name="head_tilt_link" pos="0.01 0.019 0.0285">
          <inertial pos="0.0023 -0.01863 0.0277" quat="0.997312 0.00973825 0.0726131 -0.00102702" mass="0.13631" diaginertia="0.000107452 8.72266e-05 4.39413e-05" />
          <joint name="head_tilt" range="-2.3562 1.5708" axis="0 -1 0" />
          <camera name="egocentric" pos="0.01425 -0.019 0.04975" fovy="43.3" mode="fixed" euler="0.0 -1.570796 -1.570796" />
        </body>
      </body>
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <inertial pos="0 0.00823 -0.00233" quat="0.244272 0.663575 0.244272 0.663575" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06" />
        <joint name="l_sho_pitch" range="-3.1241 3.1241" axis="0 1 0" />
        <body name="l_sho_roll_link" pos="0.019 0.0285 -0.01">
          <inertial pos="-0.01844 0.04514 0.00028" quat="0.501853 0.50038 -0.498173 0.499588" mass="0.17758" diaginertia="0.000234742 0.00022804 3.04183e-05" />
          <joint name="l_sho_roll" range="-1.7453 2.0944" axis="-1 0 0" />
          <body name="l_el_link" pos="0 0.0904 -0.0001">
            <inertial pos="-0.019 0.07033 0.0038" quat="0.483289 0.51617 -0.51617 0.483289" mass="0.04127" diaginertia="6.8785e-05 6.196e-05 1.2065e-05" />
            <joint name="l_el" range="-2.3562 2.3562" axis="1 0 0" />
          </body>
        </body>
      </body>
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <inertial pos="0 -0.00823 -0.00233" quat="-0.244272 0.663575 -0.244272 0.663575" mass="0.01176" diaginertia="4.23401e-06 3.60599e-06 1.65e-06" />
        <joint name="r_sho_pitch" range="-3.1241 3.1241" axis="0 -1 0" />
        <body name="r_sho_roll_link" pos="0.019 -0.0285 -0.01">
          <inertial pos="-0.01844 -0.04514 0.00028" quat="0.50038 0.501853 -0.499588 0.498173" mass="0.17758" diaginertia="0.000234742 0.00022804 3.04183e-05" />
          <joint name="r_sho_roll" range="-2.0944 1.7453" axis="-1 0 0" />
          <body name="r_el_link" pos="0 -0.0904 -0.0001">
            <inertial pos="-0.019 -0.07033 0.0038" quat="0.51617 0.483289 -0.483289 0.51617" mass="0.04127" diaginertia="6.8785e-05 6.196e-05 1.2065e-05" />
            <joint name="r_el" range="-2.3562 2.3562" axis="1 0 0" />
          </body>
        </body>
      </body>
      <body name="l_hip_yaw_link" pos="0 0.035 0">
        <inertial pos="-0.00157 0 -0.00774" quat="0.499041 0.500957 0.500957 0.499041" mass="0.01181" diaginertia="4.3e-06 4.12004e-06 1.50996e-06" />
        <joint name="l_hip_yaw" range="-0.7854 0.7854" axis="0 0 -1" />
        <body name="l_hip_roll_link" pos="-0.024 0 -0.0285">
          <inertial pos="0.00388 0.00028 -0.01214" quat="0.502657 0.490852 0.498494 0.507842" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05" />
          <joint name="l_hip_roll" range="-0.7854 0.7854" axis="-1 0 0" />
          <body name="l_hip_pitch_link" pos="0.0241 0.019 0">
            <inertial pos="0.00059 -0.01901 -0.08408" quat="0.999682 0.0246915 0.00447825 -0.002482" mass="0.11543" diaginertia="0.000104996 9.63044e-05 2.47492e-05" />
            <joint name="l_hip_pitch" range="-0.4887 0.4887" axis="0 1 0" />
            <body name="l_knee_link" pos="0 0 -0.11015">
              <inertial pos="0 -0.02151 -0.055" mass="0.04015" diaginertia="3.715e-05 2.751e-05 1.511e-05" />
              <joint name="l_knee" range="-2.3562 2.3562" axis="0 1 0" />
              <body name="l_ank_pitch_link" pos="0 0 -0.11">
                <inertial pos="-0.02022 -0.01872 0.01214" quat="0.490852 0.502657 0.507842 0.498494" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05" />
                <joint name="l_ank_pitch" range="-0.4887 0.4887" axis="0 -1 0" />
                <body name="l_ank_roll_link" pos="-0.0241 -0.019 0">
                  <inertial pos="0.02373 0.01037 -0.0276" quat="0.0078515 0.707601 0.0113965 0.706477" mass="0.06934" diaginertia="0.000115818 7.87135e-05 4.03389e-05" />
                  <joint name="l_ank_roll" range="-1.3963 1.3963" axis="1 0 0" />
                  <!-- <geom mesh="ll6c" class="collision" /> -->
                  <geom class="foot" pos="0.024 0.013 -0.0265" size="0.0635 0.028 0.004" />
                  <geom class="foot" pos="0.024 0.0125 -0.0265" size="0.057 0.039 0.004" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="0 -0.035 0">
        <inertial pos="-0.00157 0 -0.00774" quat="0.499041 0.500957 0.500957 0.499041" mass="0.01181" diaginertia="4.3e-06 4.12004e-06 1.50996e-06" />
        <joint name="r_hip_yaw" range="-0.7854 0.7854" axis="0 0 -1" />
        <body name="r_hip_roll_link" pos="-0.024 0 -0.0285">
          <inertial pos="0.00388 -0.00028 -0.01214" quat="0.507842 0.498494 0.490852 0.502657" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05" />
          <joint name="r_hip_roll" range="-0.7854 0.7854" axis="-1 0 0" />
          <body name="r_hip_pitch_link" pos="0.0241 -0.019 0">
            <inertial pos="0.00059 0.01901 -0.08408" quat="0.999682 -0.0246915 0.00447825 0.002482" mass="0.11543" diaginertia="0.000104996 9.63044e-05 2.47492e-05" />
            <joint name="r_hip_pitch" range="-0.4887 0.4887" axis="0 -1 0" />
            <body name="r_knee_link" pos="0 0 -0.11015">
              <inertial pos="0 0.02151 -0.055" mass="0.04015" diaginertia="3.715e-05 2.751e-05 1.511e-05" />
              <joint name="r_knee" range="-2.3562 2.3562" axis="0 -1 0" />
              <body name="r_ank_pitch_link" pos="0 0 -0.11">
                <inertial pos="-0.02022 0.01872 0.01214" quat="0.498494 0.507842 0.502657 0.490852" mass="0.17886" diaginertia="0.000125243 0.000108598 4.65693e-05" />
                <joint name="r_ank_pitch" range="-0.4887 0.4887" axis="0 1 0" />
                <body name="r_ank_roll_link" pos="-0.0241 0.019 0">
                  <inertial pos="0.02373 -0.01037 -0.0276" quat="-0.0078515 0.707601 -0.0113965 0.706477" mass="0.06934" diaginertia="0.000115818 7.87135e-05 4.03389e-05" />
                  <joint name="r_ank_roll" range="-1.3963 1.3963" axis="1 0 0" />
                  <!-- <geom mesh="rl6c" class="collision" /> -->
                  <geom class="foot" pos="0.024 -0.013 -0.0265" size="0.0635 0.028 0.004" />
                  <geom class="foot" pos="0.024 -0.0125 -0.0265" size="0.057 0.039 0.004" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="l_hip_yaw_link" body2="l_hip_pitch_link" />
    <exclude body1="r_hip_yaw_link" body2="r_hip_pitch_link" />
  </contact>

  <actuator>
    <position name="head_pan_act" joint="head_pan" />
    <position name="head_tilt_act" joint="head_tilt" />
    <position name="l_sho_pitch_act" joint="l_sho_pitch" />
    <position name="l_sho_roll_act" joint="l_sho_roll" />
    <position name="l_el_act" joint="l_el" />
    <position name="r_sho_pitch_act" joint="r_sho_pitch" />
    <position name="r_sho_roll_act" joint="r_sho_roll" />
    <position name="r_el_act" joint="r_el" />
    <position name="l_hip_yaw_act" joint="l_hip_yaw" />
    <position name="l_hip_roll_act" joint="l_hip_roll" />
    <position name="l_hip_pitch_act" joint="l_hip_pitch" />
    <position name="l_knee_act" joint="l_knee" />
    <position name="l_ank_pitch_act" joint="l_ank_pitch" />
    <position name="l_ank_roll_act" joint="l_ank_roll" />
    <position name="r_hip_yaw_act" joint="r_hip_yaw" />
    <position name="r_hip_roll_act" joint="r_hip_roll" />
    <position name="r_hip_pitch_act" joint="r_hip_pitch" />
    <position name="r_knee_act" joint="r_knee" />
    <position name="r_ank_pitch_act" joint="r_ank_pitch" />
    <position name="r_ank_roll_act" joint="r_ank_roll" />
  </actuator>
  <custom>
    <numeric name="max_velocity:r_sho_pitch" data="3.854"/>
    <numeric name="max_velocity:l_sho_pitch" data="3.854"/>
    <numeric name="max_velocity:r_sho_roll" data="3.854"/>
    <numeric name="max_velocity:l_sho_roll" data="3.854"/>
    <numeric name="max_velocity:r_el" data="3.854"/>
    <numeric name="max_velocity:l_el" data="3.854"/>
    <numeric name="max_velocity:head_pan" data="3.854"/>
    <numeric name="max_velocity:head_tilt" data="3.854"/>
    <numeric name="max_velocity:l_hip_yaw" data="3.854"/>
    <numeric name="max_velocity:l_hip_roll" data="3.854"/>
    <numeric name="max_velocity:l_hip_pitch" data="3.854"/>
    <numeric name="max_velocity:l_knee" data="3.854"/>
    <numeric name="max_velocity:l_ank_pitch" data="3.854"/>
    <numeric name="max_velocity:l_ank_roll" data="3.854"/>
    <numeric name="max_velocity:r_hip_yaw" data="3.854"/>
    <numeric name="max_velocity:r_hip_roll" data="3.854"/>
    <numeric name="max_velocity:r_hip_pitch" data="3.854"/>
    <numeric name="max_velocity:r_knee" data="3.854"/>
    <numeric name="max_velocity:r_ank_pitch" data="3.854"/>
    <numeric name="max_velocity:r_ank_roll" data="3.854"/>
  </custom>
</mujoco>
