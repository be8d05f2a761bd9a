<!-- Concept topology "wardrobe": carcass + two doors side by side above a drawer, bar handles.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.Wardrobe.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="wardrobe">
  <worldbody>
    <body name="object">
      <geom name="carcass_top" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_back" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_shelf" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="left_door">
        <joint name="left_door_joint" type="hinge" axis="0 0 -1" range="0 1.6" damping="0.3"/>
        <geom name="left_door_panel" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="left_door_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="left_door_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="left_door_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
      <body name="right_door">
        <joint name="right_door_joint" type="hinge" axis="0 0 1" range="0 1.6" damping="0.3"/>
        <geom name="right_door_panel" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="right_door_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="right_door_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="right_door_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
      <body name="drawer">
        <joint name="drawer_joint" type="slide" axis="-1 0 0" range="0 0.2" damping="2"/>
        <geom name="drawer_front" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="drawer_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="drawer_left" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="drawer_right" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="drawer_back" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="drawer_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="drawer_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="drawer_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
