<!-- Concept topology "microwave": carcass + a side-hinged door beside a control panel + vertical bar handle.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.Microwave.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="microwave">
  <worldbody>
    <body name="object">
      <geom name="carcass_top" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_back" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_panel" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="part">
        <joint name="part_joint" type="hinge" axis="0 0 1" range="0 1.6" damping="0.3"/>
        <geom name="part_panel" class="touchable" type="box" size="0.1 0.1 0.01"/>
        <geom name="handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
