<!-- Bug (authors profile): the public task's bug as the task loads it, temp.xml (GitHub 137wljs/TimeChamber,
     commit 320f700, assets/mjcf/temp.xml: the original bug scaled 1.5x with thicker third segments): torso sphere
     r 0.375, thigh/shin capsules r 0.08, foot capsules r 0.12, 4 legs at +-50/+-130 deg and 2 along +-x,
     hips +-30 deg, ankles 30..70 deg (mirrored legs -70..-30), density 2.34 (1.399 kg).
     Converted to eama's conventions: angles in radians, every geom collides with every other geom
     (contype = conaffinity = 1), joint-position servos named like their joints (kp / kv / force range /
     ctrlrange are set from the agent config), one actuator-force sensor per joint. Joint order
     (hence observation and action order) is the public file's. -->
<mujoco model="bug">
  <compiler angle="radian"/>
  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.5 0.5" density="2.34" solref="0.01 1"/>
    <position kp="85" kv="2" ctrllimited="true"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.375"/>
      <body name="leg0_thigh" pos="0 0 0">
        <geom name="leg0_aux" type="capsule" fromto="0 0 0 0.27 0.3225 0" size="0.08"/>
        <body name="leg0_hip" pos="0.27 0.3225 0">
          <joint name="hip_0" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg0_leg" type="capsule" fromto="0 0 0 0.27 0.3225 0" size="0.08"/>
          <body name="leg0_foot" pos="0.27 0.3225 0">
            <joint name="ankle_0" type="hinge" axis="-1 1 0" range="0.5236 1.2217"/>
            <geom name="leg0_ankle" type="capsule" fromto="0 0 0 0.486 0.5805 0" size="0.12"/>
          </body>
        </body>
      </body>
      <body name="leg1_thigh" pos="0 0 0">
        <geom name="leg1_aux" type="capsule" fromto="0 0 0 -0.27 0.3225 0" size="0.08"/>
        <body name="leg1_hip" pos="-0.27 0.3225 0">
          <joint name="hip_1" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg1_leg" type="capsule" fromto="0 0 0 -0.27 0.3225 0" size="0.08"/>
          <body name="leg1_foot" pos="-0.27 0.3225 0">
            <joint name="ankle_1" type="hinge" axis="1 1 0" range="-1.2217 -0.5236"/>
            <geom name="leg1_ankle" type="capsule" fromto="0 0 0 -0.486 0.5805 0" size="0.12"/>
          </body>
        </body>
      </body>
      <body name="leg2_thigh" pos="0 0 0">
        <geom name="leg2_aux" type="capsule" fromto="0 0 0 -0.3 0 0" size="0.08"/>
        <body name="leg2_hip" pos="-0.3 0 0">
          <joint name="hip_2" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg2_leg" type="capsule" fromto="0 0 0 -0.4125 0 0" size="0.08"/>
          <body name="leg2_foot" pos="-0.4125 0 0">
            <joint name="ankle_2" type="hinge" axis="0 1 0" range="-1.2217 -0.5236"/>
            <geom name="leg2_ankle" type="capsule" fromto="0 0 0 -0.825 0 0" size="0.12"/>
          </body>
        </body>
      </body>
      <body name="leg3_thigh" pos="0 0 0">
        <geom name="leg3_aux" type="capsule" fromto="0 0 0 0.3 0 0" size="0.08"/>
        <body name="leg3_hip" pos="0.3 0 0">
          <joint name="hip_3" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg3_leg" type="capsule" fromto="0 0 0 0.4125 0 0" size="0.08"/>
          <body name="leg3_foot" pos="0.4125 0 0">
            <joint name="ankle_3" type="hinge" axis="0 1 0" range="0.5236 1.2217"/>
            <geom name="leg3_ankle" type="capsule" fromto="0 0 0 0.825 0 0" size="0.12"/>
          </body>
        </body>
      </body>
      <body name="leg4_thigh" pos="0 0 0">
        <geom name="leg4_aux" type="capsule" fromto="0 0 0 -0.27 -0.3225 0" size="0.08"/>
        <body name="leg4_hip" pos="-0.27 -0.3225 0">
          <joint name="hip_4" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg4_leg" type="capsule" fromto="0 0 0 -0.27 -0.3225 0" size="0.08"/>
          <body name="leg4_foot" pos="-0.27 -0.3225 0">
            <joint name="ankle_4" type="hinge" axis="-1 1 0" range="-1.2217 -0.5236"/>
            <geom name="leg4_ankle" type="capsule" fromto="0 0 0 -0.486 -0.5805 0" size="0.12"/>
          </body>
        </body>
      </body>
      <body name="leg5_thigh" pos="0 0 0">
        <geom name="leg5_aux" type="capsule" fromto="0 0 0 0.27 -0.3225 0" size="0.08"/>
        <body name="leg5_hip" pos="0.27 -0.3225 0">
          <joint name="hip_5" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg5_leg" type="capsule" fromto="0 0 0 0.27 -0.3225 0" size="0.08"/>
          <body name="leg5_foot" pos="0.27 -0.3225 0">
            <joint name="ankle_5" type="hinge" axis="1 1 0" range="0.5236 1.2217"/>
            <geom name="leg5_ankle" type="capsule" fromto="0 0 0 0.486 -0.5805 0" size="0.12"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip_0" joint="hip_0" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_0" joint="ankle_0" ctrlrange="0.5236 1.2217"/>
    <position name="hip_1" joint="hip_1" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_1" joint="ankle_1" ctrlrange="-1.2217 -0.5236"/>
    <position name="hip_2" joint="hip_2" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_2" joint="ankle_2" ctrlrange="-1.2217 -0.5236"/>
    <position name="hip_3" joint="hip_3" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_3" joint="ankle_3" ctrlrange="0.5236 1.2217"/>
    <position name="hip_4" joint="hip_4" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_4" joint="ankle_4" ctrlrange="-1.2217 -0.5236"/>
    <position name="hip_5" joint="hip_5" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_5" joint="ankle_5" ctrlrange="0.5236 1.2217"/>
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
    <actuatorfrc name="hip_4" actuator="hip_4"/>
    <actuatorfrc name="ankle_4" actuator="ankle_4"/>
    <actuatorfrc name="hip_5" actuator="hip_5"/>
    <actuatorfrc name="ankle_5" actuator="ankle_5"/>
  </sensor>
</mujoco>
