<!-- TORO (DLR) humanoid, written from TORO_SPEC.md by generate.py: do not edit by hand;
     edit generate.py and re-run it. Provenance in README.md. -->
<mujoco model="toro">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10" />
  <custom>
    <numeric name="hand_max_opening" data="0.11" />
    <numeric name="hand_finger_width" data="0.018" />
    <numeric name="hand_palm_width" data="0.085" />
    <numeric name="hand_tcp_depth" data="0.04" />
    <numeric name="hand_length" data="0.19" />
    <numeric name="vmax_r_hip_roll" data="1.92" />
    <numeric name="vmax_r_hip_pitch" data="2.74" />
    <numeric name="vmax_r_thigh_rot" data="2.74" />
    <numeric name="vmax_r_knee" data="3.07" />
    <numeric name="vmax_r_ankle_roll" data="2.09" />
    <numeric name="vmax_r_ankle_pitch" data="3.07" />
    <numeric name="vmax_l_hip_roll" data="1.92" />
    <numeric name="vmax_l_hip_pitch" data="2.74" />
    <numeric name="vmax_l_thigh_rot" data="2.74" />
    <numeric name="vmax_l_knee" data="3.07" />
    <numeric name="vmax_l_ankle_roll" data="2.09" />
    <numeric name="vmax_l_ankle_pitch" data="3.07" />
    <numeric name="vmax_waist" data="2.74" />
    <numeric name="vmax_r_shoulder_pitch" data="1.71" />
    <numeric name="vmax_r_shoulder_abd" data="1.71" />
    <numeric name="vmax_r_upperarm_rot" data="2.27" />
    <numeric name="vmax_r_elbow" data="2.27" />
    <numeric name="vmax_r_forearm_rot" data="2.27" />
    <numeric name="vmax_r_wrist" data="2.27" />
    <numeric name="vmax_r_index_flex" data="2" />
    <numeric name="vmax_r_middle_flex" data="2" />
    <numeric name="vmax_r_ring_flex" data="2" />
    <numeric name="vmax_r_little_flex" data="2" />
    <numeric name="vmax_r_thumb_rot" data="2" />
    <numeric name="vmax_r_thumb_flex" data="2" />
    <numeric name="vmax_l_shoulder_pitch" data="1.71" />
    <numeric name="vmax_l_shoulder_abd" data="1.71" />
    <numeric name="vmax_l_upperarm_rot" data="2.27" />
    <numeric name="vmax_l_elbow" data="2.27" />
    <numeric name="vmax_l_forearm_rot" data="2.27" />
    <numeric name="vmax_l_wrist" data="2.27" />
    <numeric name="vmax_l_index_flex" data="2" />
    <numeric name="vmax_l_middle_flex" data="2" />
    <numeric name="vmax_l_ring_flex" data="2" />
    <numeric name="vmax_l_little_flex" data="2" />
    <numeric name="vmax_l_thumb_rot" data="2" />
    <numeric name="vmax_l_thumb_flex" data="2" />
  </custom>
  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" density="0" />
    </default>
    <default class="collision">
      <geom contype="2" conaffinity="1" group="3" density="0" rgba="0.8 0.3 0.3 0.4" friction="0.8 0.02 0.001" />
      <default class="foot">
        <geom friction="1.0 0.02 0.001" condim="3" />
      </default>
      <default class="finger">
        <geom friction="1.5 0.02 0.001" condim="4" solref="0.004 1" solimp="0.95 0.99 0.001" />
      </default>
    </default>
  </default>
  <asset>
    <material name="toro_grey" rgba="0.75 0.76 0.78 1" />
    <material name="toro_dark" rgba="0.25 0.27 0.3 1" />
    <material name="toro_hand" rgba="0.35 0.33 0.32 1" />
    <material name="toro_blue" rgba="0.2 0.35 0.6 1" />
  </asset>
  <worldbody>
    <body name="pelvis" pos="0 0 1.09">
      <freejoint name="root" />
      <inertial pos="0 0 0" mass="5.62" diaginertia="0.0541393 0.0271633 0.057324" />
      <geom class="visual" type="box" size="0.09 0.15 0.07" material="toro_blue" />
      <geom class="collision" name="pelvis_col" type="box" size="0.09 0.15 0.07" />
      <site name="imu_pelvis" pos="0 0 0" size="0.01" group="4" />
      <body name="r_hip_roll_link" pos="0 -0.1 -0.1255">
        <inertial pos="0 -0.018 -0.06" mass="3.16" diaginertia="0.00779467 0.00895333 0.00642533" />
        <joint name="r_hip_roll" axis="1 0 0" range="-1.571 0.785" armature="0.2" damping="1" />
        <geom class="visual" type="box" size="0.05 0.045 0.06" pos="0 -0.018 -0.06" material="toro_grey" />
        <body name="r_hip_pitch_link" pos="0 -0.035 -0.12">
          <inertial pos="0 0 0" mass="2.63" diaginertia="0.006312 0.006312 0.006312" />
          <joint name="r_hip_pitch" axis="0 1 0" range="-2.007 1.571" armature="0.2" damping="1" />
          <body name="r_thigh_rot_link" pos="0 0 0">
            <inertial pos="0 0 -0.2" mass="2.62" diaginertia="0.0309378 0.0309378 0.00528367" />
            <joint name="r_thigh_rot" axis="0 0 1" range="-2.094 2.094" armature="0.15" damping="1" />
            <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.02 0 0 -0.36" size="0.06" />
            <geom class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.36" size="0.06" name="r_thigh_col" />
            <body name="r_knee_link" pos="0 0 -0.3999">
              <inertial pos="0 0 -0.17" mass="5.74" diaginertia="0.0748592 0.0748592 0.0115757" />
              <joint name="r_knee" axis="0 1 0" range="-1.833 1.833" armature="0.2" damping="1" />
              <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.02 0 0 -0.37" size="0.05" />
              <geom class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.37" size="0.05" name="r_shank_col" />
              <body name="r_ankle_roll_link" pos="0 0.022 -0.4">
                <inertial pos="0 0 -0.01" mass="0.39" diaginertia="0.000169 0.000169 0.000234" />
                <joint name="r_ankle_roll" axis="1 0 0" range="-0.34 0.34" armature="0.1" damping="0.5" />
                <body name="r_foot" pos="0 0 -0.02">
                  <inertial pos="0.03 0 -0.055" mass="1.42" diaginertia="0.00147917 0.00502917 0.00591667" />
                  <joint name="r_ankle_pitch" axis="0 1 0" range="-0.78 0.78" armature="0.15" damping="0.5" />
                  <geom class="visual" type="box" size="0.1 0.05 0.02" pos="0.04 0 -0.06" material="toro_dark" />
                  <geom class="foot" name="r_foot_col" type="box" size="0.1 0.05 0.02" pos="0.04 0 -0.06" />
                  <site name="r_sole" pos="0.04 0 -0.08" size="0.01" group="4" />
                  <site name="r_sole_fl" pos="0.14 0.05 -0.08" size="0.005" group="4" />
                  <site name="r_sole_fr" pos="0.14 -0.05 -0.08" size="0.005" group="4" />
                  <site name="r_sole_bl" pos="-0.06 0.05 -0.08" size="0.005" group="4" />
                  <site name="r_sole_br" pos="-0.06 -0.05 -0.08" size="0.005" group="4" />
                  <site name="r_ankle_ft" pos="0 0 0" size="0.01" group="4" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="l_hip_roll_link" pos="0 0.1 -0.1255">
        <inertial pos="0 0.018 -0.06" mass="3.16" diaginertia="0.00779467 0.00895333 0.00642533" />
        <joint name="l_hip_roll" axis="-1 0 0" range="-1.571 0.785" armature="0.2" damping="1" />
        <geom class="visual" type="box" size="0.05 0.045 0.06" pos="0 0.018 -0.06" material="toro_grey" />
        <body name="l_hip_pitch_link" pos="0 0.035 -0.12">
          <inertial pos="0 0 0" mass="2.63" diaginertia="0.006312 0.006312 0.006312" />
          <joint name="l_hip_pitch" axis="0 1 0" range="-2.007 1.571" armature="0.2" damping="1" />
          <body name="l_thigh_rot_link" pos="0 0 0">
            <inertial pos="0 0 -0.2" mass="2.62" diaginertia="0.0309378 0.0309378 0.00528367" />
            <joint name="l_thigh_rot" axis="0 0 -1" range="-2.094 2.094" armature="0.15" damping="1" />
            <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.02 0 0 -0.36" size="0.06" />
            <geom class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.36" size="0.06" name="l_thigh_col" />
            <body name="l_knee_link" pos="0 0 -0.3999">
              <inertial pos="0 0 -0.17" mass="5.74" diaginertia="0.0748592 0.0748592 0.0115757" />
              <joint name="l_knee" axis="0 1 0" range="-1.833 1.833" armature="0.2" damping="1" />
              <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.02 0 0 -0.37" size="0.05" />
              <geom class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.37" size="0.05" name="l_shank_col" />
              <body name="l_ankle_roll_link" pos="0 -0.022 -0.4">
                <inertial pos="0 0 -0.01" mass="0.39" diaginertia="0.000169 0.000169 0.000234" />
                <joint name="l_ankle_roll" axis="-1 0 0" range="-0.34 0.34" armature="0.1" damping="0.5" />
                <body name="l_foot" pos="0 0 -0.02">
                  <inertial pos="0.03 0 -0.055" mass="1.42" diaginertia="0.00147917 0.00502917 0.00591667" />
                  <joint name="l_ankle_pitch" axis="0 1 0" range="-0.78 0.78" armature="0.15" damping="0.5" />
                  <geom class="visual" type="box" size="0.1 0.05 0.02" pos="0.04 0 -0.06" material="toro_dark" />
                  <geom class="foot" name="l_foot_col" type="box" size="0.1 0.05 0.02" pos="0.04 0 -0.06" />
                  <site name="l_sole" pos="0.04 0 -0.08" size="0.01" group="4" />
                  <site name="l_sole_fl" pos="0.14 0.05 -0.08" size="0.005" group="4" />
                  <site name="l_sole_fr" pos="0.14 -0.05 -0.08" size="0.005" group="4" />
                  <site name="l_sole_bl" pos="-0.06 0.05 -0.08" size="0.005" group="4" />
                  <site name="l_sole_br" pos="-0.06 -0.05 -0.08" size="0.005" group="4" />
                  <site name="l_ankle_ft" pos="0 0 0" size="0.01" group="4" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="torso" pos="0 0 0.05">
        <inertial pos="-0.02 0 0.19" mass="17.34" diaginertia="0.4624 0.301138 0.301138" />
        <joint name="waist" axis="0 0 1" range="-2.094 2.094" armature="0.2" damping="1" />
        <geom class="visual" type="box" size="0.11 0.2 0.17" pos="-0.02 0 0.2" material="toro_blue" />
        <geom class="collision" name="torso_col" type="box" size="0.11 0.2 0.17" pos="-0.02 0 0.2" />
        <site name="imu_torso" pos="0 0 0.25" size="0.01" group="4" />
        <body name="neck" pos="0.055 0 0.351">
          <inertial pos="0 0 0.03" mass="0.4" diaginertia="0.00024 0.00024 0.00024" />
          <joint name="neck_yaw" axis="0 0 1" range="-1.571 1.571" armature="0.01" damping="0.2" />
          <body name="head" pos="0 0 0.06">
            <inertial pos="0.02 0 0.06" mass="1.28" diaginertia="0.00554667 0.00618667 0.00482133" />
            <joint name="neck_pitch" axis="0 1 0" range="-0.524 1.571" armature="0.01" damping="0.2" />
            <geom class="visual" type="box" size="0.08 0.07 0.065" pos="0.02 0 0.065" material="toro_grey" />
            <geom class="collision" name="head_col" type="box" size="0.08 0.07 0.065" pos="0.02 0 0.065" />
            <camera name="head_rgbd" pos="0.1 0 0.07" xyaxes="0 -1 0 0 0 1" fovy="45" resolution="320 240" />
            <site name="head_rgbd_site" pos="0.1 0 0.07" size="0.01" group="4" xyaxes="0 -1 0 0 0 1" />
            <site name="imu_head" pos="0 0 0.05" size="0.01" group="4" />
          </body>
        </body>
        <body name="r_shoulder_pitch_link" pos="0 -0.259 0.355">
          <inertial pos="0 -0.02 0" mass="2.62" diaginertia="0.00532733 0.00532733 0.00436667" />
          <joint name="r_shoulder_pitch" axis="0 0.5 0.866025" range="-2.094 2.094" armature="0.1" damping="0.5" />
          <geom class="visual" type="sphere" size="0.06" material="toro_grey" />
          <body name="r_shoulder_abd_link" pos="0 0 0">
            <inertial pos="0 0 -0.03" mass="1.1" diaginertia="0.001485 0.001485 0.001485" />
            <joint name="r_shoulder_abd" axis="-1 0 0" range="-0.262 3.142" armature="0.1" damping="0.5" />
            <body name="r_upperarm_rot_link" pos="0 0 0">
              <inertial pos="0 0 -0.17" mass="2.36" diaginertia="0.0148877 0.0148877 0.003186" />
              <joint name="r_upperarm_rot" axis="0 0 1" range="-1.833 1.833" armature="0.05" damping="0.3" />
              <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.05" />
              <geom class="collision" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.05" name="r_upperarm_col" />
              <body name="r_elbow_link" pos="0 0 -0.3129">
                <inertial pos="0 0 -0.04" mass="0.72" diaginertia="0.000768 0.000768 0.000768" />
                <joint name="r_elbow" axis="0 -1 0" range="0 2.583" armature="0.05" damping="0.3" />
                <body name="r_forearm_rot_link" pos="0 0 0">
                  <inertial pos="0 0 -0.14" mass="2.21" diaginertia="0.0117867 0.0117867 0.00235733" />
                  <joint name="r_forearm_rot" axis="0 0 1" range="-2.531 2.06" armature="0.03" damping="0.2" />
                  <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" />
                  <geom class="collision" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" name="r_forearm_col" />
                  <body name="r_wrist_link" pos="0 0 -0.3059">
                    <inertial pos="0 0 -0.03" mass="0.39" diaginertia="0.00019825 0.00019825 0.000234" />
                    <joint name="r_wrist" axis="1 0 0" range="-1.833 1.833" armature="0.03" damping="0.2" />
                    <geom class="visual" material="toro_dark" type="capsule" fromto="0 0 0 0 0 -0.056" size="0.035" />
                    <body name="r_hand" pos="0 0 0" quat="-0.5 0.5 -0.5 -0.5">
                      <inertial pos="0.106 0 0" mass="0.35" diaginertia="0.000236979 0.000317917 0.000502396" />
                      <geom class="visual" type="box" size="0.05 0.0425 0.015" pos="0.106 0 0" material="toro_hand" />
                      <geom class="collision" name="r_palm_col" type="box" size="0.05 0.0425 0.015" pos="0.106 0 0" />
                      <geom class="finger" name="r_palm_pad" type="box" size="0.04 0.034 0.002" pos="0.106 0 0.015" />
                      <site name="r_hand_tcp" pos="0.121 0 0.055" size="0.008" group="4" />
                      <site name="r_flange" pos="0.056 0 0" size="0.008" group="4" />
                      <body name="r_index_prox" pos="0.156 -0.0285 0.004">
                        <inertial pos="0.0225 0 0" mass="0.015" diaginertia="8.1e-07 2.93625e-06 2.93625e-06" />
                        <joint name="r_index_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" name="r_index_prox_col" />
                        <body name="r_index_dist" pos="0.045 0 0">
                          <inertial pos="0.0175 0 0" mass="0.015" diaginertia="6.4e-07 1.85125e-06 1.85125e-06" />
                          <joint name="r_index_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" name="r_index_dist_col" />
                        </body>
                      </body>
                      <body name="r_middle_prox" pos="0.156 -0.0095 0.004">
                        <inertial pos="0.024 0 0" mass="0.015" diaginertia="8.1e-07 3.285e-06 3.285e-06" />
                        <joint name="r_middle_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.048 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.048 0 0" size="0.009" name="r_middle_prox_col" />
                        <body name="r_middle_dist" pos="0.048 0 0">
                          <inertial pos="0.0185 0 0" mass="0.015" diaginertia="6.4e-07 2.03125e-06 2.03125e-06" />
                          <joint name="r_middle_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.037 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.037 0 0" size="0.0081" name="r_middle_dist_col" />
                        </body>
                      </body>
                      <body name="r_ring_prox" pos="0.156 0.0095 0.004">
                        <inertial pos="0.0225 0 0" mass="0.015" diaginertia="8.1e-07 2.93625e-06 2.93625e-06" />
                        <joint name="r_ring_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" name="r_ring_prox_col" />
                        <body name="r_ring_dist" pos="0.045 0 0">
                          <inertial pos="0.0175 0 0" mass="0.015" diaginertia="6.4e-07 1.85125e-06 1.85125e-06" />
                          <joint name="r_ring_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" name="r_ring_dist_col" />
                        </body>
                      </body>
                      <body name="r_little_prox" pos="0.156 0.0285 0.004">
                        <inertial pos="0.019 0 0" mass="0.015" diaginertia="8.1e-07 2.21e-06 2.21e-06" />
                        <joint name="r_little_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.038 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.038 0 0" size="0.009" name="r_little_prox_col" />
                        <body name="r_little_dist" pos="0.038 0 0">
                          <inertial pos="0.015 0 0" mass="0.015" diaginertia="6.4e-07 1.445e-06 1.445e-06" />
                          <joint name="r_little_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.03 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.03 0 0" size="0.0081" name="r_little_dist_col" />
                        </body>
                      </body>
                      <body name="r_thumb_base" pos="0.06 -0.032 0.015">
                        <inertial pos="0 0 0.01" mass="0.015" diaginertia="1e-06 1e-06 1e-06" />
                        <joint name="r_thumb_rot" axis="1 0 0" range="0 1.4" armature="0.002" damping="0.02" />
                        <body name="r_thumb_prox" pos="0 0 0" quat="0.877583 0 -0.479426 0">
                          <inertial pos="0 0 0.02" mass="0.015" diaginertia="2.405e-06 2.405e-06 8.1e-07" />
                          <joint name="r_thumb_flex" axis="0 1 0" range="0 1.8" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0 0 0.04" size="0.0099" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0 0 0.04" size="0.0099" name="r_thumb_prox_col" />
                          <body name="r_thumb_dist" pos="0 0 0.04">
                            <inertial pos="0 0 0.015" mass="0.015" diaginertia="1.445e-06 1.445e-06 6.4e-07" />
                            <joint name="r_thumb_pip" axis="0 1 0" range="0 0.9" armature="0.002" damping="0.02" />
                            <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0 0 0.03" size="0.009" />
                            <geom class="finger" type="capsule" fromto="0 0 0 0 0 0.03" size="0.009" name="r_thumb_dist_col" />
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
        <body name="l_shoulder_pitch_link" pos="0 0.259 0.355">
          <inertial pos="0 0.02 0" mass="2.62" diaginertia="0.00532733 0.00532733 0.00436667" />
          <joint name="l_shoulder_pitch" axis="0 0.5 -0.866025" range="-2.094 2.094" armature="0.1" damping="0.5" />
          <geom class="visual" type="sphere" size="0.06" material="toro_grey" />
          <body name="l_shoulder_abd_link" pos="0 0 0">
            <inertial pos="0 0 -0.03" mass="1.1" diaginertia="0.001485 0.001485 0.001485" />
            <joint name="l_shoulder_abd" axis="1 0 0" range="-0.262 3.142" armature="0.1" damping="0.5" />
            <body name="l_upperarm_rot_link" pos="0 0 0">
              <inertial pos="0 0 -0.17" mass="2.36" diaginertia="0.0148877 0.0148877 0.003186" />
              <joint name="l_upperarm_rot" axis="0 0 -1" range="-1.833 1.833" armature="0.05" damping="0.3" />
              <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.05" />
              <geom class="collision" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.05" name="l_upperarm_col" />
              <body name="l_elbow_link" pos="0 0 -0.3129">
                <inertial pos="0 0 -0.04" mass="0.72" diaginertia="0.000768 0.000768 0.000768" />
                <joint name="l_elbow" axis="0 -1 0" range="0 2.583" armature="0.05" damping="0.3" />
                <body name="l_forearm_rot_link" pos="0 0 0">
                  <inertial pos="0 0 -0.14" mass="2.21" diaginertia="0.0117867 0.0117867 0.00235733" />
                  <joint name="l_forearm_rot" axis="0 0 -1" range="-2.531 2.06" armature="0.03" damping="0.2" />
                  <geom class="visual" material="toro_grey" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" />
                  <geom class="collision" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" name="l_forearm_col" />
                  <body name="l_wrist_link" pos="0 0 -0.3059">
                    <inertial pos="0 0 -0.03" mass="0.39" diaginertia="0.00019825 0.00019825 0.000234" />
                    <joint name="l_wrist" axis="-1 0 0" range="-1.833 1.833" armature="0.03" damping="0.2" />
                    <geom class="visual" material="toro_dark" type="capsule" fromto="0 0 0 0 0 -0.056" size="0.035" />
                    <body name="l_hand" pos="0 0 0" quat="0.5 0.5 0.5 -0.5">
                      <inertial pos="0.106 0 0" mass="0.35" diaginertia="0.000236979 0.000317917 0.000502396" />
                      <geom class="visual" type="box" size="0.05 0.0425 0.015" pos="0.106 0 0" material="toro_hand" />
                      <geom class="collision" name="l_palm_col" type="box" size="0.05 0.0425 0.015" pos="0.106 0 0" />
                      <geom class="finger" name="l_palm_pad" type="box" size="0.04 0.034 0.002" pos="0.106 0 0.015" />
                      <site name="l_hand_tcp" pos="0.121 0 0.055" size="0.008" group="4" />
                      <site name="l_flange" pos="0.056 0 0" size="0.008" group="4" />
                      <body name="l_index_prox" pos="0.156 0.0285 0.004">
                        <inertial pos="0.0225 0 0" mass="0.015" diaginertia="8.1e-07 2.93625e-06 2.93625e-06" />
                        <joint name="l_index_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" name="l_index_prox_col" />
                        <body name="l_index_dist" pos="0.045 0 0">
                          <inertial pos="0.0175 0 0" mass="0.015" diaginertia="6.4e-07 1.85125e-06 1.85125e-06" />
                          <joint name="l_index_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" name="l_index_dist_col" />
                        </body>
                      </body>
                      <body name="l_middle_prox" pos="0.156 0.0095 0.004">
                        <inertial pos="0.024 0 0" mass="0.015" diaginertia="8.1e-07 3.285e-06 3.285e-06" />
                        <joint name="l_middle_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.048 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.048 0 0" size="0.009" name="l_middle_prox_col" />
                        <body name="l_middle_dist" pos="0.048 0 0">
                          <inertial pos="0.0185 0 0" mass="0.015" diaginertia="6.4e-07 2.03125e-06 2.03125e-06" />
                          <joint name="l_middle_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.037 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.037 0 0" size="0.0081" name="l_middle_dist_col" />
                        </body>
                      </body>
                      <body name="l_ring_prox" pos="0.156 -0.0095 0.004">
                        <inertial pos="0.0225 0 0" mass="0.015" diaginertia="8.1e-07 2.93625e-06 2.93625e-06" />
                        <joint name="l_ring_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.045 0 0" size="0.009" name="l_ring_prox_col" />
                        <body name="l_ring_dist" pos="0.045 0 0">
                          <inertial pos="0.0175 0 0" mass="0.015" diaginertia="6.4e-07 1.85125e-06 1.85125e-06" />
                          <joint name="l_ring_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.035 0 0" size="0.0081" name="l_ring_dist_col" />
                        </body>
                      </body>
                      <body name="l_little_prox" pos="0.156 -0.0285 0.004">
                        <inertial pos="0.019 0 0" mass="0.015" diaginertia="8.1e-07 2.21e-06 2.21e-06" />
                        <joint name="l_little_flex" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                        <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.038 0 0" size="0.009" />
                        <geom class="finger" type="capsule" fromto="0 0 0 0.038 0 0" size="0.009" name="l_little_prox_col" />
                        <body name="l_little_dist" pos="0.038 0 0">
                          <inertial pos="0.015 0 0" mass="0.015" diaginertia="6.4e-07 1.445e-06 1.445e-06" />
                          <joint name="l_little_pip" axis="0 -1 0" range="0 1.6" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0.03 0 0" size="0.0081" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0.03 0 0" size="0.0081" name="l_little_dist_col" />
                        </body>
                      </body>
                      <body name="l_thumb_base" pos="0.06 0.032 0.015">
                        <inertial pos="0 0 0.01" mass="0.015" diaginertia="1e-06 1e-06 1e-06" />
                        <joint name="l_thumb_rot" axis="-1 0 0" range="0 1.4" armature="0.002" damping="0.02" />
                        <body name="l_thumb_prox" pos="0 0 0" quat="0.877583 0 -0.479426 0">
                          <inertial pos="0 0 0.02" mass="0.015" diaginertia="2.405e-06 2.405e-06 8.1e-07" />
                          <joint name="l_thumb_flex" axis="0 1 0" range="0 1.8" armature="0.002" damping="0.02" />
                          <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0 0 0.04" size="0.0099" />
                          <geom class="finger" type="capsule" fromto="0 0 0 0 0 0.04" size="0.0099" name="l_thumb_prox_col" />
                          <body name="l_thumb_dist" pos="0 0 0.04">
                            <inertial pos="0 0 0.015" mass="0.015" diaginertia="1.445e-06 1.445e-06 6.4e-07" />
                            <joint name="l_thumb_pip" axis="0 1 0" range="0 0.9" armature="0.002" damping="0.02" />
                            <geom class="visual" material="toro_hand" type="capsule" fromto="0 0 0 0 0 0.03" size="0.009" />
                            <geom class="finger" type="capsule" fromto="0 0 0 0 0 0.03" size="0.009" name="l_thumb_dist_col" />
                          </body>
                        </body>
                      </body>
                    </body>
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
    <motor name="r_hip_roll" joint="r_hip_roll" ctrlrange="-176 176" />
    <motor name="r_hip_pitch" joint="r_hip_pitch" ctrlrange="-100 100" />
    <motor name="r_thigh_rot" joint="r_thigh_rot" ctrlrange="-100 100" />
    <motor name="r_knee" joint="r_knee" ctrlrange="-165 165" />
    <motor name="r_ankle_roll" joint="r_ankle_roll" ctrlrange="-50 50" />
    <motor name="r_ankle_pitch" joint="r_ankle_pitch" ctrlrange="-165 165" />
    <motor name="l_hip_roll" joint="l_hip_roll" ctrlrange="-176 176" />
    <motor name="l_hip_pitch" joint="l_hip_pitch" ctrlrange="-100 100" />
    <motor name="l_thigh_rot" joint="l_thigh_rot" ctrlrange="-100 100" />
    <motor name="l_knee" joint="l_knee" ctrlrange="-165 165" />
    <motor name="l_ankle_roll" joint="l_ankle_roll" ctrlrange="-50 50" />
    <motor name="l_ankle_pitch" joint="l_ankle_pitch" ctrlrange="-165 165" />
    <motor name="waist" joint="waist" ctrlrange="-100 100" />
    <motor name="r_shoulder_pitch" joint="r_shoulder_pitch" ctrlrange="-100 100" />
    <motor name="r_shoulder_abd" joint="r_shoulder_abd" ctrlrange="-100 100" />
    <motor name="r_upperarm_rot" joint="r_upperarm_rot" ctrlrange="-40 40" />
    <motor name="r_elbow" joint="r_elbow" ctrlrange="-40 40" />
    <motor name="r_forearm_rot" joint="r_forearm_rot" ctrlrange="-40 40" />
    <motor name="r_wrist" joint="r_wrist" ctrlrange="-40 40" />
    <motor name="l_shoulder_pitch" joint="l_shoulder_pitch" ctrlrange="-100 100" />
    <motor name="l_shoulder_abd" joint="l_shoulder_abd" ctrlrange="-100 100" />
    <motor name="l_upperarm_rot" joint="l_upperarm_rot" ctrlrange="-40 40" />
    <motor name="l_elbow" joint="l_elbow" ctrlrange="-40 40" />
    <motor name="l_forearm_rot" joint="l_forearm_rot" ctrlrange="-40 40" />
    <motor name="l_wrist" joint="l_wrist" ctrlrange="-40 40" />
    <position name="neck_yaw" joint="neck_yaw" kp="40" kv="1.5" forcerange="-8.4 8.4" ctrlrange="-1.571 1.571" />
    <position name="neck_pitch" joint="neck_pitch" kp="40" kv="1.5" forcerange="-8.4 8.4" ctrlrange="-0.524 1.571" />
    <position name="r_thumb_rot" joint="r_thumb_rot" kp="4" kv="0.15" forcerange="-1.5 1.5" ctrlrange="0 1.4" />
    <position name="r_thumb_flex" joint="r_thumb_flex" kp="4" kv="0.15" forcerange="-1.5 1.5" ctrlrange="0 1.8" />
    <position name="r_index_flex" joint="r_index_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="r_middle_flex" joint="r_middle_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="r_ring_flex" joint="r_ring_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="r_little_flex" joint="r_little_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="l_thumb_rot" joint="l_thumb_rot" kp="4" kv="0.15" forcerange="-1.5 1.5" ctrlrange="0 1.4" />
    <position name="l_thumb_flex" joint="l_thumb_flex" kp="4" kv="0.15" forcerange="-1.5 1.5" ctrlrange="0 1.8" />
    <position name="l_index_flex" joint="l_index_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="l_middle_flex" joint="l_middle_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="l_ring_flex" joint="l_ring_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
    <position name="l_little_flex" joint="l_little_flex" kp="4" kv="0.15" forcerange="-1.2 1.2" ctrlrange="0 1.6" />
  </actuator>
  <equality>
    <joint joint1="r_index_pip" joint2="r_index_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="r_middle_pip" joint2="r_middle_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="r_ring_pip" joint2="r_ring_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="r_little_pip" joint2="r_little_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="r_thumb_pip" joint2="r_thumb_flex" polycoef="0 0.5 0 0 0" solref="0.005 1" />
    <joint joint1="l_index_pip" joint2="l_index_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="l_middle_pip" joint2="l_middle_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="l_ring_pip" joint2="l_ring_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="l_little_pip" joint2="l_little_flex" polycoef="0 1 0 0 0" solref="0.005 1" />
    <joint joint1="l_thumb_pip" joint2="l_thumb_flex" polycoef="0 0.5 0 0 0" solref="0.005 1" />
  </equality>
  <sensor>
    <accelerometer name="torso_acc" site="imu_torso" />
    <gyro name="torso_gyro" site="imu_torso" />
    <framequat name="torso_quat" objtype="site" objname="imu_torso" />
    <accelerometer name="head_acc" site="imu_head" />
    <gyro name="head_gyro" site="imu_head" />
    <framequat name="head_quat" objtype="site" objname="imu_head" />
    <force name="r_ankle_force" site="r_ankle_ft" />
    <torque name="r_ankle_torque" site="r_ankle_ft" />
    <force name="l_ankle_force" site="l_ankle_ft" />
    <torque name="l_ankle_torque" site="l_ankle_ft" />
  </sensor>
  <keyframe>
    <key name="stand" qpos="-0.0168485 0 1.09 1 0 0 0 0 -0.347841 0 0.73729 0 -0.389449 0 -0.347841 0 0.73729 0 -0.389449 0 0 0 0.05 0.15 0 0.3 0 0 0 0 0 0 0 0 0 0 0 0 0 0.05 0.15 0 0.3 0 0 0 0 0 0 0 0 0 0 0 0 0" />
  </keyframe>
</mujoco>
