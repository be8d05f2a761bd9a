<!-- Concept topology "prismatic_drawer": carcass + one drawer on a slide + bar handle.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.PrismaticDrawer.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="prismatic_drawer">
  <worldbody>
    <body name="object">
      <geom name="carcass_top" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.01 0.1"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.01 0.1"/>
      <geom name="carcass_back" class="object" type="box" size="0.01 0.1 0.1"/>
      <body name="part">
        <joint name="part_joint" type="slide" axis="-1 0 0" range="0 0.25" damping="2"/>
        <geom name="part_front" class="touchable" type="box" size="0.01 0.1 0.1"/>
        <geom name="part_bottom" class="object" type="box" size="0.1 0.1 0.005"/>
        <geom name="part_left" class="object" type="box" size="0.1 0.005 0.1"/>
        <geom name="part_right" class="object" type="box" size="0.1 0.005 0.1"/>
        <geom name="part_back" class="object" type="box" size="0.005 0.1 0.1"/>
        <geom name="handle_bar" class="touchable" type="capsule" size="0.01 0.05"
              rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_a" class="object" type="box" size="0.02 0.007 0.007"
              rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_b" class="object" type="box" size="0.02 0.007 0.007"
              rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
