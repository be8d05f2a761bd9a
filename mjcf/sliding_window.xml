<!-- Concept topology "sliding_window": a frame with a fixed upper pane + a sash on a vertical
     slide + bar handle. Poses and sizes here are placeholders:
     sage_jax.concepts.blueprints.SlidingWindow.layout writes every one of them, by name, for
     each instance. -->
<mujoco model="sliding_window">
  <worldbody>
    <body name="object">
      <geom name="carcass_top" class="object" type="box" size="0.02 0.2 0.01"/>
      <geom name="carcass_bottom" class="object" type="box" size="0.02 0.2 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.02 0.01 0.2"/>
      <geom name="carcass_right" class="object" type="box" size="0.02 0.01 0.2"/>
      <geom name="carcass_pane" class="object" type="box" size="0.003 0.2 0.1"/>
      <body name="part">
        <joint name="part_joint" type="slide" axis="0 0 1" range="0 0.1" damping="2"/>
        <geom name="part_sash" class="touchable" type="box" size="0.01 0.2 0.1"/>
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
