<!-- Ant: 8 actuated DOF (4 legs x hip + ankle). Geometry of the classic four-legged ant (torso sphere r 0.25, capsule legs r 0.08, hips +-40 deg, ankles 30..100 deg).
     Actuators are joint-position servos whose
     ctrlrange equals the joint range (radians), and whose
     kp / kv / forcerange defaults below are overridden from the agent config. Every geom collides
     with every other geom (contype = conaffinity = 1) so agents push each other. -->
<mujoco model="ant">
  <compiler angle="radian"/>
  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.5 0.5" density="5.0" solref="0.01 1"/>
    <position kp="40" kv="1.0" forcerange="-6 6" ctrllimited="true"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.25"/>
      <body name="leg0_thigh" pos="0 0 0">
        <geom name="leg0_thigh" type="capsule" fromto="0 0 0 0.2000 0.2000 0" size="0.08"/>
        <body name="leg0_shin" pos="0.2000 0.2000 0">
          <joint name="hip_0" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
          <geom name="leg0_hip" type="capsule" fromto="0 0 0 0.2000 0.2000 0" size="0.08"/>
          <body name="leg0_foot" pos="0.2000 0.2000 0">
            <joint name="ankle_0" type="hinge" axis="-0.7071 0.7071 0" range="0.5236 1.7453"/>
            <geom name="leg0_foot" type="capsule" fromto="0 0 0 0.4000 0.4000 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="leg1_thigh" pos="0 0 0">
        <geom name="leg1_thigh" type="capsule" fromto="0 0 0 -0.2000 0.2000 0" size="0.08"/>
        <body name="leg1_shin" pos="-0.2000 0.2000 0">
          <joint name="hip_1" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
          <geom name="leg1_hip" type="capsule" fromto="0 0 0 -0.2000 0.2000 0" size="0.08"/>
          <body name="leg1_foot" pos="-0.2000 0.2000 0">
            <joint name="ankle_1" type="hinge" axis="-0.7071 -0.7071 0" range="0.5236 1.7453"/>
            <geom name="leg1_foot" type="capsule" fromto="0 0 0 -0.4000 0.4000 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="leg2_thigh" pos="0 0 0">
        <geom name="leg2_thigh" type="capsule" fromto="0 0 0 -0.2000 -0.2000 0" size="0.08"/>
        <body name="leg2_shin" pos="-0.2000 -0.2000 0">
          <joint name="hip_2" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
          <geom name="leg2_hip" type="capsule" fromto="0 0 0 -0.2000 -0.2000 0" size="0.08"/>
          <body name="leg2_foot" pos="-0.2000 -0.2000 0">
            <joint name="ankle_2" type="hinge" axis="0.7071 -0.7071 0" range="0.5236 1.7453"/>
            <geom name="leg2_foot" type="capsule" fromto="0 0 0 -0.4000 -0.4000 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="leg3_thigh" pos="0 0 0">
        <geom name="leg3_thigh" type="capsule" fromto="0 0 0 0.2000 -0.2000 0" size="0.08"/>
        <body name="leg3_shin" pos="0.2000 -0.2000 0">
          <joint name="hip_3" type="hinge" axis="0 0 1" range="-0.6981 0.6981"/>
          <geom name="leg3_hip" type="capsule" fromto="0 0 0 0.2000 -0.2000 0" size="0.08"/>
          <body name="leg3_foot" pos="0.2000 -0.2000 0">
            <joint name="ankle_3" type="hinge" axis="0.7071 0.7071 0" range="0.5236 1.7453"/>
            <geom name="leg3_foot" type="capsule" fromto="0 0 0 0.4000 -0.4000 0" size="0.08"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip_0" joint="hip_0" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_0" joint="ankle_0" ctrlrange="0.5236 1.7453"/>
    <position name="hip_1" joint="hip_1" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_1" joint="ankle_1" ctrlrange="0.5236 1.7453"/>
    <position name="hip_2" joint="hip_2" ctrlrange="-0.6981 0.6981"/>
    <position name="ankle_2" joint="ankle_2" ctrlrange="0.5236 1.7453"/>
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
