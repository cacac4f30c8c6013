<mujoco model="baxter scene">
  <!-- Baxter in a workcell. World frame = Baxter base frame (x forward, y left, z up).
       Table top at z = -0.15 m (0.78 m above the floor at z = -0.93 m). The workstation frame
       (body and site "workstation") lies on the table top at (0.65, 0, -0.15), axes parallel to the
       base frame; the turntable (hinge "turntable", top at z = -0.13 m) is at (0.60, 0.45).
       Parts and tools are added at run time with MjSpec (see docs/robots.md). -->
  <include file="baxter.xml"/>

  <statistic center="0.5 0 0" extent="1.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-25" offwidth="1280" offheight="960"/>
  </visual>

  <default>
    <default class="workcell">
      <geom contype="1" conaffinity="1" condim="3" friction="0.8 0.02 0.001"/>
      <default class="workcell_visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
    </default>
  </default>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="table_top" rgba="0.72 0.6 0.45 1"/>
    <material name="table_leg" rgba="0.3 0.3 0.3 1"/>
    <material name="workstation" rgba="0.85 0.85 0.85 1"/>
    <material name="turntable" rgba="0.15 0.15 0.15 1"/>
    <material name="turntable_mark" rgba="0.9 0.9 0.1 1"/>
  </asset>

  <worldbody>
    <light pos="0.5 0 2.0" dir="0 0 -1" directional="true"/>
    <light pos="1.5 -1.0 1.5" dir="-0.6 0.4 -0.7" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" pos="0 0 -0.93" size="0 0 0.05" type="plane" material="groundplane" class="workcell"/>

    <body name="table" pos="0.8 0 -0.15" childclass="workcell">
      <!-- body origin = centre of the table top surface -->
      <geom name="table_top" type="box" size="0.4 0.7 0.02" pos="0 0 -0.02" material="table_top"/>
      <geom class="workcell_visual" type="box" size="0.025 0.025 0.37" pos="0.35 0.65 -0.41" material="table_leg"/>
      <geom class="workcell_visual" type="box" size="0.025 0.025 0.37" pos="0.35 -0.65 -0.41" material="table_leg"/>
      <geom class="workcell_visual" type="box" size="0.025 0.025 0.37" pos="-0.35 0.65 -0.41" material="table_leg"/>
      <geom class="workcell_visual" type="box" size="0.025 0.025 0.37" pos="-0.35 -0.65 -0.41" material="table_leg"/>
    </body>

    <body name="workstation" pos="0.65 0 -0.15" childclass="workcell">
      <!-- frame on the table top where parts are assembled; the mat is visual only -->
      <geom class="workcell_visual" type="box" size="0.15 0.2 0.0005" pos="0 0 0.0005" material="workstation"/>
      <site name="workstation" size="0.01" group="4" rgba="0 0 1 1"/>
    </body>

    <body name="turntable" pos="0.6 0.45 -0.15" childclass="workcell">
      <geom name="turntable_base" type="cylinder" size="0.08 0.005" pos="0 0 0.005" material="table_leg"/>
      <body name="turntable_plate" pos="0 0 0.01">
        <inertial pos="0 0 0.005" mass="0.5" diaginertia="0.0028 0.0028 0.0056"/>
        <joint name="turntable" type="hinge" axis="0 0 1" damping="0.5" armature="0.01"/>
        <geom name="turntable_plate" type="cylinder" size="0.15 0.005" pos="0 0 0.005" material="turntable"/>
        <geom class="workcell_visual" type="box" size="0.13 0.004 0.0006" pos="0 0 0.0106" material="turntable_mark"/>
        <site name="turntable" pos="0 0 0.01" size="0.01" group="4" rgba="0 0 1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- the PAD rig's stepper motor: position servo on the plate angle (rad) -->
    <position name="turntable" joint="turntable" kp="5" dampratio="1" ctrlrange="-6.2832 6.2832" forcerange="-2 2"/>
  </actuator>
</mujoco>
