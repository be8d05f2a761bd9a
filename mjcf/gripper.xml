<!-- Floating parallel-jaw gripper: 3 slide + 3 hinge joints (yaw, pitch, roll about the TCP,
     so the slide joints are the TCP position), two slide fingers closing along the hand's z.
     Position actuators on every joint; gravity compensated. TCP frame: +x approach. -->
<mujoco model="gripper">
  <worldbody>
    <body name="hand" pos="-0.1 0 0.42" gravcomp="1">
      <joint name="hand_x" type="slide" axis="1 0 0" range="-0.45 0.75" damping="50"/>
      <joint name="hand_y" type="slide" axis="0 1 0" range="-0.6 0.6" damping="50"/>
      <joint name="hand_z" type="slide" axis="0 0 1" range="-0.37 0.45" damping="50"/>
      <joint name="hand_yaw" type="hinge" axis="0 0 1" pos="0.1 0 0" range="-2.6 2.6"
             damping="0.8" armature="0.01"/>
      <joint name="hand_pitch" type="hinge" axis="0 1 0" pos="0.1 0 0" range="-1.2 1.2"
             damping="0.8" armature="0.01"/>
      <joint name="hand_roll" type="hinge" axis="1 0 0" pos="0.1 0 0" range="-3.3 3.3"
             damping="0.8" armature="0.01"/>
      <geom name="palm" type="box" pos="0.065 0 0" size="0.015 0.015 0.055" mass="0.5"
            rgba="0.25 0.25 0.28 1"/>
      <geom name="wrist" type="capsule" fromto="0 0 0 0.05 0 0" size="0.012" mass="0.05"
            rgba="0.25 0.25 0.28 1"/>
      <site name="tcp" pos="0.1 0 0" size="0.005"/>
      <!-- Wrist camera above the palm, looking along the approach, 30° down toward the jaws
           (image up: the hand's +z); its rays pass through the hand's own geoms. -->
      <camera name="wrist" pos="0.03 0 0.07" xyaxes="0 -1 0 0.5 0 0.866" fovy="70"/>
      <body name="finger_left" pos="0.1 0 0" gravcomp="1">
        <joint name="finger_left" type="slide" axis="0 0 1" range="0 0.045" damping="10"
               armature="0.05"/>
        <geom name="finger_left" type="box" pos="0 0 0.006" size="0.02 0.012 0.006" mass="0.05"
              contype="2" condim="3" friction="1.2 0.005 0.0001" rgba="0.85 0.85 0.88 1"/>
      </body>
      <body name="finger_right" pos="0.1 0 0" gravcomp="1">
        <joint name="finger_right" type="slide" axis="0 0 -1" range="0 0.045" damping="10"
               armature="0.05"/>
        <geom name="finger_right" type="box" pos="0 0 -0.006" size="0.02 0.012 0.006"
              mass="0.05" contype="2" condim="3" friction="1.2 0.005 0.0001"
              rgba="0.85 0.85 0.88 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hand_x" joint="hand_x" kp="1000" ctrlrange="-0.45 0.75"/>
    <position name="hand_y" joint="hand_y" kp="1000" ctrlrange="-0.6 0.6"/>
    <position name="hand_z" joint="hand_z" kp="1000" ctrlrange="-0.37 0.45"/>
    <position name="hand_yaw" joint="hand_yaw" kp="10" ctrlrange="-2.6 2.6"/>
    <position name="hand_pitch" joint="hand_pitch" kp="10" ctrlrange="-1.2 1.2"/>
    <position name="hand_roll" joint="hand_roll" kp="10" ctrlrange="-3.3 3.3"/>
    <position name="finger_left" joint="finger_left" kp="300" ctrlrange="0 0.045"/>
    <position name="finger_right" joint="finger_right" kp="300" ctrlrange="0 0.045"/>
  </actuator>
</mujoco>
