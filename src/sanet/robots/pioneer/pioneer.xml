<!-- A Pioneer-3-DX-like differential-drive base with a camera mast, from primitives: a red
     box body on two side wheels and a rear caster, a sonar ring across its front, a laser
     scanner at the front of the top plate and an aluminium mast at the back carrying a
     camera head at 0.95 m. Origin on the floor at the centre of the wheel axle, x forward. -->
<mujoco model="pioneer">
  <worldbody>
    <body name="base">
      <geom type="box" size="0.21 0.17 0.085" pos="-0.02 0 0.16" rgba="0.72 0.08 0.06 1"/>
      <geom type="box" size="0.225 0.185 0.006" pos="-0.02 0 0.251" rgba="0.08 0.08 0.08 1"/>
      <geom type="cylinder" size="0.0975 0.025" pos="0 0.2 0.0975" euler="1.5708 0 0" rgba="0.05 0.05 0.05 1"/>
      <geom type="cylinder" size="0.0975 0.025" pos="0 -0.2 0.0975" euler="1.5708 0 0" rgba="0.05 0.05 0.05 1"/>
      <geom type="cylinder" size="0.04 0.012" pos="0 0.2 0.0975" euler="1.5708 0 0" rgba="0.8 0.7 0.1 1"/>
      <geom type="cylinder" size="0.04 0.012" pos="0 -0.2 0.0975" euler="1.5708 0 0" rgba="0.8 0.7 0.1 1"/>
      <geom type="sphere" size="0.04" pos="-0.19 0 0.04" rgba="0.1 0.1 0.1 1"/>
      <!-- the sonar ring: eight gold transducers across the front face -->
      <geom type="box" size="0.012 0.17 0.035" pos="0.195 0 0.17" rgba="0.15 0.15 0.15 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 0.14 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 0.10 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 0.06 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 0.02 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 -0.02 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 -0.06 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 -0.10 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <geom type="cylinder" size="0.018 0.004" pos="0.208 -0.14 0.17" euler="0 1.5708 0" rgba="0.85 0.7 0.25 1"/>
      <!-- a laser scanner at the front of the top plate: a blue-grey body, a dark window -->
      <geom type="box" size="0.078 0.078 0.07" pos="0.12 0 0.327" rgba="0.35 0.42 0.55 1"/>
      <geom type="box" size="0.01 0.07 0.025" pos="0.2 0 0.33" rgba="0.03 0.03 0.05 1"/>
      <!-- the mast at the back and its camera head -->
      <geom type="cylinder" size="0.018 0.33" pos="-0.17 0 0.587" rgba="0.75 0.75 0.78 1"/>
      <geom type="box" size="0.05 0.09 0.04" pos="-0.15 0 0.91" rgba="0.06 0.06 0.06 1"/>
      <geom type="cylinder" size="0.022 0.01" pos="-0.095 0.04 0.91" euler="0 1.5708 0" rgba="0.3 0.3 0.4 1"/>
      <geom type="cylinder" size="0.022 0.01" pos="-0.095 -0.04 0.91" euler="0 1.5708 0" rgba="0.3 0.3 0.4 1"/>
    </body>
  </worldbody>
</mujoco>
