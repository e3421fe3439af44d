<!-- Ant (authors profile): the public task's ant, nv_ant.xml (GitHub 137wljs/TimeChamber, commit 320f700,
     assets/mjcf/nv_ant.xml): torso sphere r 0.25, capsules r 0.08, hips +-40 deg, ankles 30..100 deg
     (ankles 2 and 3 at -100..-30 deg as in the file), density 5 (0.911 kg).
     Converted to eama's conventions: angles in radians, every geom collides with every other geom
     (contype = conaffinity = 1), joint-position servos named like their joints (kp / kv / force range /
     ctrlrange are set from the agent config), one actuator-force sensor per joint. Joint order
     (hence observation and action order) is the public file's. -->
<mujoco model="ant">
  <compiler angle="radian"/>
  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.5 0.5" density="5.0" solref="0.01 1"/>
    <position kp="85" kv="2" ctrllimited="true"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.25"/>
      <geom name="leg0_aux" type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
      <body name="leg0_hip" pos="0.2 0.2 0">
        <joint name="hip_0" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
        <geom name="leg0_leg" type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
        <body name="leg0_foot" pos="0.2 0.2 0">
          <joint name="ankle_0" type="hinge" axis="-1 1 0" range="0.5236 1.7453"/>
          <geom name="leg0_ankle" type="capsule" fromto="0 0 0 0.4 0.4 0" size="0.08"/>
        </body>
      </body>
      <geom name="leg1_aux" type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
      <body name="leg1_hip" pos="-0.2 0.2 0">
        <joint name="hip_1" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
        <geom name="leg1_leg" type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
        <body name="leg1_foot" pos="-0.2 0.2 0">
          <joint name="ankle_1" type="hinge" axis="1 1 0" range="-1.7453 -0.5236"/>
          <geom name="leg1_ankle" type="capsule" fromto="0 0 0 -0.4 0.4 0" size="0.08"/>
        </body>
      </body>
      <geom name="leg2_aux" type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
      <body name="leg2_hip" pos="-0.2 -0.2 0">
        <joint name="hip_2" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
        <geom name="leg2_leg" type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
        <body name="leg2_foot" pos="-0.2 -0.2 0">
          <joint name="ankle_2" type="hinge" axis="-1 1 0" range="-1.7453 -0.5236"/>
          <geom name="leg2_ankle" type="capsule" fromto="0 0 0 -0.4 -0.4 0" size="0.08"/>
        </body>
      </body>
      <geom name="leg3_aux" type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
      <body name="leg3_hip" pos="0.2 -0.2 0">
        <joint name="hip_3" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
        <geom name="leg3_leg" type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
        <body name="leg3_foot" pos="0.2 -0.2 0">
          <joint name="ankle_3" type="hinge" axis="1 1 0" range="0.5236 1.7453"/>
          <geom name="leg3_ankle" type="capsule" fromto="0 0 0 0.4 -0.4 0" size="0.08"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip_0" joint="hip_0" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_0" joint="ankle_0" ctrlrange="0.5236 1.7453"/>
    <position name="hip_1" joint="hip_1" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_1" joint="ankle_1" ctrlrange="-1.7453 -0.5236"/>
    <position name="hip_2" joint="hip_2" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_2" joint="ankle_2" ctrlrange="-1.7453 -0.5236"/>
    <position name="hip_3" joint="hip_3" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_3" joint="ankle_3" ctrlrange="0.5236 1.7453"/>
  </actuator>
  <sensor>
    <actuatorfrc name="hip_0" actuator="hip_0"/>
    <actuatorfrc name="ankle_0" actuator="ankle_0"/>
    <actuatorfrc name="hip_1" actuator="hip_1"/>
    <actuatorfrc name="ankle_1" actuator="ankle_1"/>
    <actuatorfrc name="hip_2" actuator="hip_2"/>
    <actuatorfrc name="ankle_2" actuator="ankle_2"/>
    <actuatorfrc name="hip_3" actuator="hip_3"/>
    <actuatorfrc name="ankle_3" actuator="ankle_3"/>
  </sensor>
</mujoco>
