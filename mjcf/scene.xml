<!-- The shared scene: floor, light, one material (mjx.ray needs one), the camera, physics
     options. The gripper and one object template are merged into it by sage_jax/sim/mjcf.py. -->
<mujoco model="sage_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="implicitfast" cone="pyramidal" iterations="2"
          ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" condim="1"/>
    <default class="object">
      <geom density="300" rgba="0.72 0.58 0.42 1"/>
    </default>
    <!-- Geoms the fingers touch: the only contact pairs in the scene (bit 2). -->
    <default class="touchable">
      <geom conaffinity="2" condim="3" friction="1.2 0.005 0.0001" density="300"
            rgba="0.55 0.43 0.30 1"/>
    </default>
    <!-- Free objects (bit 8): against the fingers, each other, the table and the floor. -->
    <default class="graspable">
      <geom contype="8" conaffinity="10" condim="3" friction="1.2 0.005 0.0001" density="400"
            rgba="0.35 0.55 0.75 1"/>
    </default>
    <!-- Objects others are set on (a bowl to stack into): static bodies that a free object's
         bottom geoms (bit 16, FreeObject.bottom) rest on; the hand passes through them. -->
    <default class="support">
      <geom contype="0" conaffinity="16" condim="3" friction="1.2 0.005 0.0001"
            rgba="0.35 0.55 0.75 1"/>
    </default>
    <!-- Objects no stage acts on (distractors): static bodies, seen but never touched. -->
    <default class="passive">
      <geom contype="0" conaffinity="0" rgba="0.35 0.55 0.75 1"/>
    </default>
  </default>
  <asset>
    <material name="matte" rgba="0.5 0.5 0.5 1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 2" dir="0.2 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="matte" conaffinity="8"
          condim="3"/>
    <!-- Looks from behind and above the gripper at the object (front faces -x). -->
    <camera name="front" pos="-0.3 0 0.8" xyaxes="0 -1 0 0.559 0 0.829" fovy="50"/>
  </worldbody>
</mujoco>
