<!-- Concept topology "kettle": a closed body with a spout and a grip + a lid on a vertical
     slide + loop knob. Poses and sizes here are placeholders:
     sage_jax.concepts.blueprints.Kettle.layout writes every one of them, by name, for each
     instance. -->
<mujoco model="kettle">
  <worldbody>
    <body name="object">
      <geom name="carcass_body" class="object" type="box" size="0.1 0.1 0.1"/>
      <geom name="carcass_spout" class="object" type="box" size="0.01 0.03 0.01"/>
      <geom name="carcass_grip" class="object" type="box" size="0.01 0.01 0.05"/>
      <body name="part">
        <joint name="part_joint" type="slide" axis="0 0 1" range="0 0.12" damping="2"/>
        <geom name="part_lid" class="object" type="box" size="0.05 0.05 0.004"/>
        <geom name="handle_bar" class="touchable" type="capsule" size="0.01 0.04" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_post_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
