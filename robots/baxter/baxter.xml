<mujoco model="baxter">
  <!-- Rethink Robotics Baxter: kinematics, limits, masses and inertias transcribed from Rethink's
       baxter_description URDF (BSD-3); primitive collision geometry; electric parallel grippers.
       World frame = Baxter "base" frame (x forward, z up, at the top of the pedestal). See docs/robots.md. -->
  <compiler angle="radian" autolimits="true"/>

  <option integrator="implicitfast" timestep="0.002"/>

  <default>
    <default class="baxter">
      <joint axis="0 0 1" damping="0.7"/>
      <position dampratio="1" inheritrange="1"/>
      <site group="4" size="0.008" rgba="1 0.5 0 1"/>
      <default class="visual">
        <geom type="cylinder" contype="0" conaffinity="0" group="2" material="baxter_red"/>
        <default class="visual_dark">
          <geom material="baxter_dark"/>
        </default>
      </default>
      <!-- Contact bits: 1 = world (torso, table, parts), 2 = left arm, 4 = right arm. An arm touches the
           world and the other arm, never itself (its links overlap at the joint housings). -->
      <default class="left_collision">
        <geom type="capsule" group="3" contype="2" conaffinity="5" rgba="0.9 0.3 0.3 0.4"/>
      </default>
      <default class="right_collision">
        <geom type="capsule" group="3" contype="4" conaffinity="3" rgba="0.9 0.3 0.3 0.4"/>
      </default>
      <default class="body_collision">
        <geom group="3" contype="1" conaffinity="1" rgba="0.3 0.3 0.9 0.4"/>
      </default>
      <default class="endpoint">
        <site group="4" size="0.01" rgba="0 1 0 1"/>
      </default>
      <default class="ft">
        <site group="4" size="0.005" rgba="1 1 0 1"/>
      </default>
      <default class="s0">
        <joint range="-1.70167993878 1.70167993878" armature="0.1"/>
        <position kp="1000" forcerange="-50 50"/>
      </default>
      <default class="s1">
        <joint range="-2.147 1.047" armature="0.1"/>
        <position kp="2000" forcerange="-100 100"/>
      </default>
      <default class="e0">
        <joint range="-3.05417993878 3.05417993878" armature="0.1"/>
        <position kp="1000" forcerange="-50 50"/>
      </default>
      <default class="e1">
        <joint range="-0.05 2.618" armature="0.1"/>
        <position kp="1000" forcerange="-50 50"/>
      </default>
      <default class="w0">
        <joint range="-3.059 3.059" armature="0.05"/>
        <position kp="300" forcerange="-15 15"/>
      </default>
      <default class="w1">
        <joint range="-1.57079632679 2.094" armature="0.05"/>
        <position kp="300" forcerange="-15 15"/>
      </default>
      <default class="w2">
        <joint range="-3.059 3.059" armature="0.05"/>
        <position kp="300" forcerange="-15 15"/>
      </default>
      <default class="head_pan">
        <joint range="-1.57079632679 1.57079632679" armature="0.01"/>
        <position kp="20" forcerange="-10 10"/>
      </default>
      <default class="gripper">
        <!-- Rethink electric parallel gripper: ctrl = finger opening per side (m); force per finger
             about 35 N (the tendon averages the two fingers, so the tendon force range is 2 x 35 N). -->
        <position kp="2000" ctrlrange="0 0.02" forcerange="-70 70"/>
        <default class="finger">
          <joint type="slide" range="0 0.02" damping="5" armature="0.01"/>
        </default>
        <default class="finger_visual">
          <geom type="box" size="0.01 0.004 0.035" pos="0 0 0.035" contype="0" conaffinity="0" group="2"
            material="baxter_grey"/>
        </default>
        <default class="finger_pad">
          <geom type="box" size="0.01 0.004 0.035" pos="0 0 0.035" group="3" condim="4" friction="1.2 0.02 0.001"
            solref="0.004 1" rgba="0.3 0.9 0.3 0.4"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="baxter_red" rgba="0.5 0.1 0.1 1"/>
    <material name="baxter_dark" rgba="0.2 0.2 0.2 1"/>
    <material name="baxter_grey" rgba="0.6 0.6 0.6 1"/>
    <material name="baxter_screen" rgba="0.05 0.05 0.05 1"/>
  </asset>

  <worldbody>
    <body name="torso" childclass="baxter">
      <!-- torso and pedestal: fixed to the world (URDF joints torso_t0, pedestal_fixed) -->
      <inertial pos="0 0 0" mass="35.336455" fullinertia="1.849155 1.662671 0.802239 -0.000354 -0.154188 0.003292"/>
      <site name="base" class="endpoint"/>
      <geom class="visual_dark" type="box" size="0.12 0.15 0.27" pos="-0.03 0 0.27"/>
      <geom class="body_collision" type="box" size="0.12 0.15 0.27" pos="-0.03 0 0.27"/>
      <geom class="visual_dark" type="box" size="0.1 0.1 0.42" pos="-0.03 0 -0.46"/>
      <geom class="body_collision" type="box" size="0.1 0.1 0.42" pos="-0.03 0 -0.46"/>
      <geom class="visual_dark" type="box" size="0.35 0.35 0.04" pos="-0.03 0 -0.89"/>
      <geom class="body_collision" type="box" size="0.35 0.35 0.04" pos="-0.03 0 -0.89"/>
      <geom class="visual_dark" type="cylinder" size="0.085 0.005" pos="0.0947 0 0.817"/>
      <body name="head" pos="0.06 0 0.686">
        <inertial pos="0 0 0" mass="0.547767" fullinertia="0.004641 0.003295 0.003415 0.000159 0.000242 -0.001324"/>
        <joint name="head_pan" class="head_pan"/>
        <geom class="visual_dark" type="cylinder" size="0.05 0.04" pos="0 0 0.04"/>
        <geom class="visual" type="box" size="0.109 0.08 0.01" pos="0.1227 0 0"
          quat="0.45309853 0.54286437 0.54286437 0.45309853" material="baxter_screen"/>
        <geom class="body_collision" type="sphere" size="0.13" pos="0.04 0 0.02"/>
        <site name="head_camera" pos="0.12839 0 0.06368" quat="0.45309853 0.54286437 0.54286437 0.45309853"/>
      </body>
    <body name="left_arm_mount" pos="0.024645 0.219645 0.118588" quat="0.92387918 0 0 0.38268428">
      <body name="left_upper_shoulder" pos="0.055695 0 0.011038" gravcomp="1">
        <inertial pos="0.01783 0.00086 0.19127" mass="5.70044" fullinertia="0.04709102262 0.03766976455 0.03595988478 0.00012787556 0.00614870039 0.00078086899"/>
        <joint name="left_s0" class="s0"/>
        <geom class="visual" type="cylinder" size="0.06" fromto="0 0 0 0 0 0.2722"/>
        <geom class="left_collision" size="0.06" fromto="0 0 0.03 0 0 0.2422"/>
        <body name="left_lower_shoulder" pos="0.069 0 0.27035" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
          <inertial pos="0.06845 0.00269 -0.00529" mass="3.22698" fullinertia="0.01175209419 0.0278859752 0.02078749298 -0.00030096398 0.00207675762 -0.00018821993"/>
          <joint name="left_s1" class="s1"/>
          <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
          <geom class="left_collision" size="0.06" fromto="0 0 -0.03 0 0 0.03"/>
          <body name="left_upper_elbow" pos="0.102 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
            <inertial pos="-0.00276 0.00132 0.18086" mass="4.31272" fullinertia="0.02661733557 0.02844355207 0.01248008322 0.00029270634 0.00392189887 0.0010838933"/>
            <joint name="left_e0" class="e0"/>
            <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.107 0 0 0"/>
            <geom class="left_collision" size="0.06" fromto="0 0 -0.077 0 0 -0.03"/>
            <geom class="visual" type="cylinder" size="0.06" fromto="0 0 0.005 0 0 0.278"/>
            <geom class="left_collision" size="0.06" fromto="0 0 0.035 0 0 0.248"/>
            <body name="left_lower_elbow" pos="0.069 0 0.26242" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
              <inertial pos="0.02611 0.00159 -0.01117" mass="2.07206" fullinertia="0.00711582686 0.01318227876 0.00926852064 0.00036036173 0.0007459496 -0.00019663418"/>
              <joint name="left_e1" class="e1"/>
              <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
              <geom class="left_collision" size="0.06" fromto="0 0 -0.02 0 0 0.02"/>
              <body name="left_upper_forearm" pos="0.10359 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                <inertial pos="-0.00168 0.0046 0.13952" mass="2.24665" fullinertia="0.01667742825 0.01675457264 0.0037463115 0.00018403705 0.00018657629 -0.00064732352"/>
                <joint name="left_w0" class="w0"/>
                <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.088 0 0 0"/>
                <geom class="left_collision" size="0.06" fromto="0 0 -0.058 0 0 -0.03"/>
                <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.01559 0 0 0.25641"/>
                <geom class="left_collision" size="0.06" fromto="0 0 0.01441 0 0 0.22641"/>
                <body name="left_lower_forearm" pos="0.01 0 0.2707" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
                  <inertial pos="0.06041 0.00697 0.006" mass="1.60979" fullinertia="0.00387607152 0.00700537914 0.0055275524 -0.00044384784 -0.00021115038 0.00015348067"/>
                  <joint name="left_w1" class="w1"/>
                  <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
                  <geom class="left_collision" size="0.06" fromto="0 0 -0.02 0 0 0.02"/>
                  <body name="left_wrist" pos="0.115975 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                    <inertial pos="0.00198 0.00125 0.01855" mass="0.35093" fullinertia="0.00025289155 0.0002688601 0.0003074118 0.00000575311 -0.00000159345 -0.00000519818"/>
                    <joint name="left_w2" class="w2"/>
                    <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.0825 0 0 0.0825"/>
                    <geom class="left_collision" size="0.06" fromto="0 0 -0.0525 0 0 0.0525"/>
                    <body name="left_hand" pos="0 0 0.11355" gravcomp="1">
                      <inertial pos="0.01093 0.00042 -0.01532" mass="0.19125" fullinertia="0.00017588 0.00021166377 0.00023745397 0.00000147073 0.0000243633 0.00000172689"/>
                      <geom class="visual_dark" type="cylinder" size="0.04" fromto="0 0 -0.0464 0 0 0"/>
                      <geom class="left_collision" size="0.04" fromto="0 0 -0.0282 0 0 -0.0182"/>
                      <site name="left_wrist_ft" class="ft"/>
                      <body name="left_gripper_base" childclass="gripper" gravcomp="1">
                        <inertial pos="0 0 0.01" mass="0.3" diaginertia="0.0003 0.0003 0.0002"/>
                        <geom class="visual_dark" type="box" size="0.02 0.04 0.0125" pos="0 0 0.0125"/>
                        <geom class="left_collision" type="box" size="0.02 0.04 0.0125" pos="0 0 0.0125"/>
                        <site name="left_gripper" pos="0 0 0.025" class="endpoint"/>
                        <body name="left_l_finger" pos="0 0.006 0.025" gravcomp="1">
                          <inertial pos="0 0 0.035" mass="0.02" diaginertia="1e-5 1e-5 2e-6"/>
                          <joint name="left_l_finger_joint" class="finger" axis="0 1 0"/>
                          <geom class="finger_visual"/>
                          <geom class="finger_pad" contype="2" conaffinity="5"/>
                        </body>
                        <body name="left_r_finger" pos="0 -0.006 0.025" gravcomp="1">
                          <inertial pos="0 0 0.035" mass="0.02" diaginertia="1e-5 1e-5 2e-6"/>
                          <joint name="left_r_finger_joint" class="finger" axis="0 -1 0"/>
                          <geom class="finger_visual"/>
                          <geom class="finger_pad" contype="2" conaffinity="5"/>
                        </body>
                        <body name="left_tool_mount" pos="0 0 0.06">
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
    <body name="right_arm_mount" pos="0.024645 -0.219645 0.118588" quat="0.92387918 0 0 -0.38268428">
      <body name="right_upper_shoulder" pos="0.055695 0 0.011038" gravcomp="1">
        <inertial pos="0.01783 0.00086 0.19127" mass="5.70044" fullinertia="0.04709102262 0.03766976455 0.03595988478 0.00012787556 0.00614870039 0.00078086899"/>
        <joint name="right_s0" class="s0"/>
        <geom class="visual" type="cylinder" size="0.06" fromto="0 0 0 0 0 0.2722"/>
        <geom class="right_collision" size="0.06" fromto="0 0 0.03 0 0 0.2422"/>
        <body name="right_lower_shoulder" pos="0.069 0 0.27035" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
          <inertial pos="0.06845 0.00269 -0.00529" mass="3.22698" fullinertia="0.01175209419 0.0278859752 0.02078749298 -0.00030096398 0.00207675762 -0.00018821993"/>
          <joint name="right_s1" class="s1"/>
          <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
          <geom class="right_collision" size="0.06" fromto="0 0 -0.03 0 0 0.03"/>
          <body name="right_upper_elbow" pos="0.102 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
            <inertial pos="-0.00276 0.00132 0.18086" mass="4.31272" fullinertia="0.02661733557 0.02844355207 0.01248008322 0.00029270634 0.00392189887 0.0010838933"/>
            <joint name="right_e0" class="e0"/>
            <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.107 0 0 0"/>
            <geom class="right_collision" size="0.06" fromto="0 0 -0.077 0 0 -0.03"/>
            <geom class="visual" type="cylinder" size="0.06" fromto="0 0 0.005 0 0 0.278"/>
            <geom class="right_collision" size="0.06" fromto="0 0 0.035 0 0 0.248"/>
            <body name="right_lower_elbow" pos="0.069 0 0.26242" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
              <inertial pos="0.02611 0.00159 -0.01117" mass="2.07206" fullinertia="0.00711582686 0.01318227876 0.00926852064 0.00036036173 0.0007459496 -0.00019663418"/>
              <joint name="right_e1" class="e1"/>
              <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
              <geom class="right_collision" size="0.06" fromto="0 0 -0.02 0 0 0.02"/>
              <body name="right_upper_forearm" pos="0.10359 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                <inertial pos="-0.00168 0.0046 0.13952" mass="2.24665" fullinertia="0.01667742825 0.01675457264 0.0037463115 0.00018403705 0.00018657629 -0.00064732352"/>
                <joint name="right_w0" class="w0"/>
                <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.088 0 0 0"/>
                <geom class="right_collision" size="0.06" fromto="0 0 -0.058 0 0 -0.03"/>
                <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.01559 0 0 0.25641"/>
                <geom class="right_collision" size="0.06" fromto="0 0 0.01441 0 0 0.22641"/>
                <body name="right_lower_forearm" pos="0.01 0 0.2707" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
                  <inertial pos="0.06041 0.00697 0.006" mass="1.60979" fullinertia="0.00387607152 0.00700537914 0.0055275524 -0.00044384784 -0.00021115038 0.00015348067"/>
                  <joint name="right_w1" class="w1"/>
                  <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.05 0 0 0.05"/>
                  <geom class="right_collision" size="0.06" fromto="0 0 -0.02 0 0 0.02"/>
                  <body name="right_wrist" pos="0.115975 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                    <inertial pos="0.00198 0.00125 0.01855" mass="0.35093" fullinertia="0.00025289155 0.0002688601 0.0003074118 0.00000575311 -0.00000159345 -0.00000519818"/>
                    <joint name="right_w2" class="w2"/>
                    <geom class="visual" type="cylinder" size="0.06" fromto="0 0 -0.0825 0 0 0.0825"/>
                    <geom class="right_collision" size="0.06" fromto="0 0 -0.0525 0 0 0.0525"/>
                    <body name="right_hand" pos="0 0 0.11355" gravcomp="1">
                      <inertial pos="0.01093 0.00042 -0.01532" mass="0.19125" fullinertia="0.00017588 0.00021166377 0.00023745397 0.00000147073 0.0000243633 0.00000172689"/>
                      <geom class="visual_dark" type="cylinder" size="0.04" fromto="0 0 -0.0464 0 0 0"/>
                      <geom class="right_collision" size="0.04" fromto="0 0 -0.0282 0 0 -0.0182"/>
                      <site name="right_wrist_ft" class="ft"/>
                      <body name="right_gripper_base" childclass="gripper" gravcomp="1">
                        <inertial pos="0 0 0.01" mass="0.3" diaginertia="0.0003 0.0003 0.0002"/>
                        <geom class="visual_dark" type="box" size="0.02 0.04 0.0125" pos="0 0 0.0125"/>
                        <geom class="right_collision" type="box" size="0.02 0.04 0.0125" pos="0 0 0.0125"/>
                        <site name="right_gripper" pos="0 0 0.025" class="endpoint"/>
                        <body name="right_l_finger" pos="0 0.006 0.025" gravcomp="1">
                          <inertial pos="0 0 0.035" mass="0.02" diaginertia="1e-5 1e-5 2e-6"/>
                          <joint name="right_l_finger_joint" class="finger" axis="0 1 0"/>
                          <geom class="finger_visual"/>
                          <geom class="finger_pad" contype="4" conaffinity="3"/>
                        </body>
                        <body name="right_r_finger" pos="0 -0.006 0.025" gravcomp="1">
                          <inertial pos="0 0 0.035" mass="0.02" diaginertia="1e-5 1e-5 2e-6"/>
                          <joint name="right_r_finger_joint" class="finger" axis="0 -1 0"/>
                          <geom class="finger_visual"/>
                          <geom class="finger_pad" contype="4" conaffinity="3"/>
                        </body>
                        <body name="right_tool_mount" pos="0 0 0.06">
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

  <contact>
    <!-- the shoulder housings sit on the torso -->
    <exclude body1="torso" body2="left_upper_shoulder"/>
    <exclude body1="torso" body2="right_upper_shoulder"/>
  </contact>

  <tendon>
    <fixed name="left_gripper_split">
      <joint joint="left_l_finger_joint" coef="0.5"/>
      <joint joint="left_r_finger_joint" coef="0.5"/>
    </fixed>
    <fixed name="right_gripper_split">
      <joint joint="right_l_finger_joint" coef="0.5"/>
      <joint joint="right_r_finger_joint" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <joint joint1="left_l_finger_joint" joint2="left_r_finger_joint" solimp="0.95 0.99 0.001" solref="0.005 1"/>
    <joint joint1="right_l_finger_joint" joint2="right_r_finger_joint" solimp="0.95 0.99 0.001" solref="0.005 1"/>
  </equality>

  <actuator>
    <position class="s0" name="left_s0" joint="left_s0"/>
    <position class="s1" name="left_s1" joint="left_s1"/>
    <position class="e0" name="left_e0" joint="left_e0"/>
    <position class="e1" name="left_e1" joint="left_e1"/>
    <position class="w0" name="left_w0" joint="left_w0"/>
    <position class="w1" name="left_w1" joint="left_w1"/>
    <position class="w2" name="left_w2" joint="left_w2"/>
    <position class="gripper" name="left_gripper" tendon="left_gripper_split"/>
    <position class="s0" name="right_s0" joint="right_s0"/>
    <position class="s1" name="right_s1" joint="right_s1"/>
    <position class="e0" name="right_e0" joint="right_e0"/>
    <position class="e1" name="right_e1" joint="right_e1"/>
    <position class="w0" name="right_w0" joint="right_w0"/>
    <position class="w1" name="right_w1" joint="right_w1"/>
    <position class="w2" name="right_w2" joint="right_w2"/>
    <position class="gripper" name="right_gripper" tendon="right_gripper_split"/>
    <position class="head_pan" name="head_pan" joint="head_pan"/>
  </actuator>

  <sensor>
    <jointactuatorfrc name="left_s0_torque" joint="left_s0"/>
    <jointactuatorfrc name="left_s1_torque" joint="left_s1"/>
    <jointactuatorfrc name="left_e0_torque" joint="left_e0"/>
    <jointactuatorfrc name="left_e1_torque" joint="left_e1"/>
    <jointactuatorfrc name="left_w0_torque" joint="left_w0"/>
    <jointactuatorfrc name="left_w1_torque" joint="left_w1"/>
    <jointactuatorfrc name="left_w2_torque" joint="left_w2"/>
    <jointactuatorfrc name="right_s0_torque" joint="right_s0"/>
    <jointactuatorfrc name="right_s1_torque" joint="right_s1"/>
    <jointactuatorfrc name="right_e0_torque" joint="right_e0"/>
    <jointactuatorfrc name="right_e1_torque" joint="right_e1"/>
    <jointactuatorfrc name="right_w0_torque" joint="right_w0"/>
    <jointactuatorfrc name="right_w1_torque" joint="right_w1"/>
    <jointactuatorfrc name="right_w2_torque" joint="right_w2"/>
    <jointactuatorfrc name="head_pan_torque" joint="head_pan"/>
    <force name="left_wrist_force" site="left_wrist_ft"/>
    <torque name="left_wrist_torque" site="left_wrist_ft"/>
    <force name="right_wrist_force" site="right_wrist_ft"/>
    <torque name="right_wrist_torque" site="right_wrist_ft"/>
  </sensor>

  <custom>
    <!-- joint velocity limits (rad/s) from the URDF; MuJoCo has no native joint velocity limit -->
    <numeric name="max_velocity/left_s0" data="1.5"/>
    <numeric name="max_velocity/left_s1" data="1.5"/>
    <numeric name="max_velocity/left_e0" data="1.5"/>
    <numeric name="max_velocity/left_e1" data="1.5"/>
    <numeric name="max_velocity/left_w0" data="4.0"/>
    <numeric name="max_velocity/left_w1" data="4.0"/>
    <numeric name="max_velocity/left_w2" data="4.0"/>
    <numeric name="max_velocity/right_s0" data="1.5"/>
    <numeric name="max_velocity/right_s1" data="1.5"/>
    <numeric name="max_velocity/right_e0" data="1.5"/>
    <numeric name="max_velocity/right_e1" data="1.5"/>
    <numeric name="max_velocity/right_w0" data="4.0"/>
    <numeric name="max_velocity/right_w1" data="4.0"/>
    <numeric name="max_velocity/right_w2" data="4.0"/>
    <numeric name="max_velocity/head_pan" data="1.0"/>
  </custom>

  <keyframe>
    <!-- untucked home pose (robots.baxter.load().home()), grippers open -->
    <key name="home"
      qpos="0 -0.08 -1 -1.19 1.94 0.67 1.03 -0.5 0.02 0.02 0.08 -1 1.19 1.94 -0.67 1.03 0.5 0.02 0.02"
      ctrl="-0.08 -1 -1.19 1.94 0.67 1.03 -0.5 0.02 0.08 -1 1.19 1.94 -0.67 1.03 0.5 0.02 0"/>
  </keyframe>
</mujoco>
