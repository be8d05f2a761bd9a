<!-- Concept topology "laptop": a flat base with a finger notch at its front + a lid on a hinge along its back edge
     (grasped at its front edge, over the notch).
     Poses and sizes here are placeholders: sage_jax.concepts.blueprints.Laptop.layout
     writes every one of them, by name, for each instance. -->
<mujoco model="laptop">
  <worldbody>
    <body name="object">
      <geom name="carcass_base" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_left" class="object" type="box" size="0.1 0.1 0.01"/>
      <geom name="carcass_right" class="object" type="box" size="0.1 0.1 0.01"/>
      <body name="part">
        <joint name="part_joint" type="hinge" axis="0 1 0" range="0 1.8" damping="0.05"/>
        <geom name="part_lid" class="touchable" type="box" size="0.1 0.1 0.01"/>
      </body>
    </body>
  </worldbody>
</mujoco>
