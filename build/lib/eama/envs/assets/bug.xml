<!-- Bug: 12 actuated DOF (6 legs x hip + ankle), the six-legged sumo bug geometry scaled x1.15: bulkier, heavier, stronger actuation.
     Actuators are joint-position servos whose
     ctrlrange equals the joint range (radians), and whose
     kp / kv / forcerange defaults below are overridden from the agent config. Every geom collides
     with every other geom (contype = conaffinity = 1) so agents push each other. -->
<mujoco model="bug">
  <compiler angle="radian"/>
  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.5 0.5" density="5.0" solref="0.01 1"/>
    <position kp="20" kv="3.0" forcerange="-15 15" ctrllimited="true"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.2875"/>
      <body name="leg0_thigh" pos="0 0 0">
        <geom name="leg0_thigh" type="capsule" fromto="0 0 0 0.1992 0.1150 0" size="0.092"/>
        <body name="leg0_shin" pos="0.1992 0.1150 0">
          <joint name="hip_0" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg0_hip" type="capsule" fromto="0 0 0 0.1992 0.1150 0" size="0.092"/>
          <body name="leg0_foot" pos="0.1992 0.1150 0">
            <joint name="ankle_0" type="hinge" axis="-0.5000 0.8660 0" range="0.5236 1.2217"/>
            <geom name="leg0_foot" type="capsule" fromto="0 0 0 0.3486 0.2012 0" size="0.092"/>
          </body>
        </body>
      </body>
      <body name="leg1_thigh" pos="0 0 0">
        <geom name="leg1_thigh" type="capsule" fromto="0 0 0 0.0000 0.2300 0" size="0.092"/>
        <body name="leg1_shin" pos="0.0000 0.2300 0">
          <joint name="hip_1" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg1_hip" type="capsule" fromto="0 0 0 0.0000 0.2300 0" size="0.092"/>
          <body name="leg1_foot" pos="0.0000 0.2300 0">
            <joint name="ankle_1" type="hinge" axis="-1.0000 0.0000 0" range="0.5236 1.2217"/>
            <geom name="leg1_foot" type="capsule" fromto="0 0 0 0.0000 0.4025 0" size="0.092"/>
          </body>
        </body>
      </body>
      <body name="leg2_thigh" pos="0 0 0">
        <geom name="leg2_thigh" type="capsule" fromto="0 0 0 -0.1992 0.1150 0" size="0.092"/>
        <body name="leg2_shin" pos="-0.1992 0.1150 0">
          <joint name="hip_2" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg2_hip" type="capsule" fromto="0 0 0 -0.1992 0.1150 0" size="0.092"/>
          <body name="leg2_foot" pos="-0.1992 0.1150 0">
            <joint name="ankle_2" type="hinge" axis="-0.5000 -0.8660 0" range="0.5236 1.2217"/>
            <geom name="leg2_foot" type="capsule" fromto="0 0 0 -0.3486 0.2013 0" size="0.092"/>
          </body>
        </body>
      </body>
      <body name="leg3_thigh" pos="0 0 0">
        <geom name="leg3_thigh" type="capsule" fromto="0 0 0 -0.1992 -0.1150 0" size="0.092"/>
        <body name="leg3_shin" pos="-0.1992 -0.1150 0">
          <joint name="hip_3" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg3_hip" type="capsule" fromto="0 0 0 -0.1992 -0.1150 0" size="0.092"/>
          <body name="leg3_foot" pos="-0.1992 -0.1150 0">
            <joint name="ankle_3" type="hinge" axis="0.5000 -0.8660 0" range="0.5236 1.2217"/>
            <geom name="leg3_foot" type="capsule" fromto="0 0 0 -0.3486 -0.2012 0" size="0.092"/>
          </body>
        </body>
      </body>
      <body name="leg4_thigh" pos="0 0 0">
        <geom name="leg4_thigh" type="capsule" fromto="0 0 0 -0.0000 -0.2300 0" size="0.092"/>
        <body name="leg4_shin" pos="-0.0000 -0.2300 0">
          <joint name="hip_4" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg4_hip" type="capsule" fromto="0 0 0 -0.0000 -0.2300 0" size="0.092"/>
          <body name="leg4_foot" pos="-0.0000 -0.2300 0">
            <joint name="ankle_4" type="hinge" axis="1.0000 -0.0000 0" range="0.5236 1.2217"/>
            <geom name="leg4_foot" type="capsule" fromto="0 0 0 -0.0000 -0.4025 0" size="0.092"/>
          </body>
        </body>
      </body>
      <body name="leg5_thigh" pos="0 0 0">
        <geom name="leg5_thigh" type="capsule" fromto="0 0 0 0.1992 -0.1150 0" size="0.092"/>
        <body name="leg5_shin" pos="0.1992 -0.1150 0">
          <joint name="hip_5" type="hinge" axis="0 0 1" range="-0.5236 0.5236"/>
          <geom name="leg5_hip" type="capsule" fromto="0 0 0 0.1992 -0.1150 0" size="0.092"/>
          <body name="leg5_foot" pos="0.1992 -0.1150 0">
            <joint name="ankle_5" type="hinge" axis="0.5000 0.8660 0" range="0.5236 1.2217"/>
            <geom name="leg5_foot" type="capsule" fromto="0 0 0 0.3486 -0.2012 0" size="0.092"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip_0" joint="hip_0" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_0" joint="ankle_0" ctrlrange="0.5236 1.2217"/>
    <position name="hip_1" joint="hip_1" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_1" joint="ankle_1" ctrlrange="0.5236 1.2217"/>
    <position name="hip_2" joint="hip_2" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_2" joint="ankle_2" ctrlrange="0.5236 1.2217"/>
    <position name="hip_3" joint="hip_3" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_3" joint="ankle_3" ctrlrange="0.5236 1.2217"/>
    <position name="hip_4" joint="hip_4" ctrlrange="-0.5236 0.5236"/>
    <position name="ankle_4" joint="ankle_4" ctrlrange="0.5236 1.2217"/>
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
