<!-- Concept topology "bucket": an open bucket + an arc handle on a hinge across its rim.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.Bucket.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="bucket">
  <worldbody>
    <body name="object">
      <geom name="carcass_bottom" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_front" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_back" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="part">
        <joint name="part_joint" type="hinge" axis="0 1 0" range="0 1.5" damping="0.02"/>
        <geom name="handle_bar" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_arm_a" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
        <geom name="handle_arm_b" class="object" type="box" size="0.02 0.01 0.01" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
