<!-- Concept topology "faucet": a column with a spout + a lever pivoting on top.
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.Faucet.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="faucet">
  <worldbody>
    <body name="object">
      <geom name="carcass_plate" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_column" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_spout" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="part">
        <joint name="part_joint" type="hinge" axis="0 0 1" range="0 1" damping="0.3"
               armature="0.005"/>
        <geom name="part_hub" class="object" type="box" size="0.1 0.1 0.01"/>
        <geom name="handle_arm" class="touchable" type="capsule" size="0.01 0.05" rgba="0.75 0.75 0.78 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
