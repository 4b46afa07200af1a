<mujoco model="feeding_utensil_2dof">
  <!--
    The 2-DoF (pitch, roll) feeding utensil of FLAIR / REPeat (after Sundaresan et al. 2023).
    Kinematics from empriselab/FLAIR kortex_description/tools/feeding_utensil/feeding_utensil.xacro
    (kinematics.md §5): base -> pitch joint 0.0395 m, axis (0,-1,0), +-pi/2;
    pitch link -> roll joint 0.045083 m, axis (1,0,0), continuous; roll link -> tip 0.095 m.
    fork_tip = feeding_utensil_tip rotated rpy (pi/2, 0, pi/2): its +z runs along the tines out of
    their tips, +x across the tine row, +y is the fork face normal.
    Inertials are the xacro's. FLAIR ships meshes only; the primitive collision geometry below is
    sized to the mesh extents (kinematics.md §5 table): base box = mesh AABB, pitch link box = mesh
    AABB, roll link = the roll hub here; its neck, head bar and tines come from skills/fork.py
    (FLAIR's ~30 mm tines, the row narrowing from 19 to 12 mm; roll mesh AABB y +-9.5 mm).
    Collision bits: utensil geoms are contype 2 and collide with the arm (1) and environment (4).
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="utensil">
      <joint armature="0.001" damping="0.05"/>
      <geom contype="2" conaffinity="5" rgba="0.85 0.85 0.9 1" group="3"/>
    </default>
  </default>
  <worldbody>
    <body name="utensil_base" childclass="utensil">
      <inertial pos="0.0061112 0.00063068 0.019952" mass="0.097534"
                fullinertia="3.6765e-05 2.7292e-05 3.9785e-05 4.6072e-08 -2.3579e-07 -6.4287e-09"/>
      <!-- ATI Nano25 F/T sensor frame: the utensil hangs below it (REPeat hardware setup). -->
      <site name="ft_sensor" size="0.004" rgba="0 0 1 1"/>
      <geom name="utensil_base_col" type="box" pos="0.00351 0 -0.0015" size="0.04551 0.024 0.0195"/>
      <body name="utensil_pitch_link" pos="0.0395 0 0">
        <inertial pos="0.027347 0.0056419 -0.00036659" mass="0.019491"
                  fullinertia="2.528e-06 8.9887e-07 2.2752e-06 2.6211e-09 -3.5082e-09 -1.4142e-09"/>
        <joint name="utensil_pitch" axis="0 -1 0" range="-1.5707963267948966 1.5707963267948966"/>
        <geom name="utensil_pitch_col" type="box" pos="0.02355 0.00335 -0.00035" size="0.01555 0.01 0.01"/>
        <body name="utensil_roll_link" pos="0.045083 0 0">
          <inertial pos="0.011976 -0.00049403 -0.00081409" mass="0.072775"
                    fullinertia="1.821e-05 1.062e-05 1.0557e-05 -4.1084e-09 -1.448e-07 -1.5136e-09"/>
          <joint name="utensil_roll" axis="1 0 0" limited="false"/>
          <geom name="utensil_roll_hub_col" type="cylinder" fromto="0 0 0 0.02 0 0" size="0.009"/>
          <!-- The neck, the head bar and the four tines are added by robots/model.py from the one fork
               geometry (skills/fork.py), which the MPM fork and the skills' clearance model read too. -->
          <site name="fork_tip" pos="0.095 0 0" quat="0.5 0.5 0.5 0.5" size="0.003" rgba="1 0 0 1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
