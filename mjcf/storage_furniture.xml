<!-- Concept topology "storage_furniture": carcass + two stacked drawers + a door below, bar handles.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.StorageFurniture.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="storage_furniture">
  <worldbody>
    <body name="object">
      <geom name="carcass_top" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_back" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_shelf" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_rail" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="upper_drawer">
        <joint name="upper_drawer_joint" type="slide" axis="-1 0 0" range="0 0.2" damping="2"/>
        <geom name="upper_drawer_front" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="upper_drawer_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="upper_drawer_left" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="upper_drawer_right" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="upper_drawer_back" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="upper_drawer_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="upper_drawer_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="upper_drawer_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
      <body name="lower_drawer">
        <joint name="lower_drawer_joint" type="slide" axis="-1 0 0" range="0 0.2" damping="2"/>
        <geom name="lower_drawer_front" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="lower_drawer_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="lower_drawer_left" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="lower_drawer_right" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="lower_drawer_back" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="lower_drawer_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="lower_drawer_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="lower_drawer_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
      <body name="door">
        <joint name="door_joint" type="hinge" axis="0 0 1" range="0 1.6" damping="0.3"/>
        <geom name="door_panel" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="door_handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="door_handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="door_handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
