<!--
  The `ball_in_box` rig (thesis §1.4.1): the RX60-like arm holding the
  container of ball_box.xml (attached under `ft_sensor_body` by
  lfd_nodes/sim/ball_in_box.py) with a steel ball inside.
-->
<mujoco model="ball_in_box_scene">
  <include file="rx60.xml"/>
  <include file="workcell.xml"/>

  <worldbody>
    <!-- steel ball, Ø 20 mm, 7850 kg/m³ → 0.0329 kg (NOMINAL, equal to
         lfd_nodes.sim.ball_in_box.NOMINAL_BALL); inertia 2/5·m·r².
         condim 6. Both the spin and the rolling friction come from the
         Hertzian contact: a 0.32 N steel ball of R = 10 mm on polypropylene
         (E* ≈ 1.5 GPa) has a contact radius a = (3FR/4E*)^(1/3) ≈ 0.12 mm.
         Torsional (spin) friction 2e-5 m: the patch resists spinning with
         (3π/16)·μ·a·N ≈ 2e-5 m × N. MuJoCo's default (0.005 m, a patch
         half the ball's radius) stopped the ball spinning in the floor-wall
         corner, so rolling along a wall it had to slide on the wall
         (μ = 0.3) and stuck there up to ≈ 2.7° of pitch (measured on the
         rig); with 2e-5 it rolls along the wall from ≈ 0.2°.
         Rolling friction 5e-6 m: a hard sphere rolling on a viscoelastic
         plane loses a fraction α of the elastic work at the contact (Tabor;
         K. L. Johnson, Contact Mechanics, 1985, §9.2), a resisting moment of
         (3/16)·α·a·N; polypropylene's loss tangent ≈ 0.05-0.1 at room
         temperature gives α = π·tan δ ≈ 0.15-0.3, so (3/16)·0.2·0.12 mm
         ≈ 5e-6 m × N: the ball starts rolling on slopes above ≈ 0.03°,
         as a steel ball on a smooth plastic floor does. The value was
         MuJoCo's default (1e-4 m) until 2026-12-19: a dead band of 0.57°,
         twenty times the physical one, in which a slowly rolling ball
         stopped 12-31 mm short of the hole at pitches that roll a real
         ball. MuJoCo takes the larger of two geoms' coefficients, so the
         container's walls (ball_box.xml) carry the same values. -->
    <body name="ball" pos="0.6 0 0.27">
      <freejoint name="ball_joint"/>
      <inertial pos="0 0 0" mass="0.0329" diaginertia="1.316e-6 1.316e-6 1.316e-6"/>
      <geom name="ball_geom" type="sphere" size="0.01" density="0" condim="6"
            friction="0.3 2e-5 5e-6" solref="0.004 1" contype="1" conaffinity="1"
            rgba="0.75 0.75 0.78 1"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- tool axis horizontal along +x (q2 + q3 + q5 = 90°), wrist well away
         from its singularity (q5 = -50°); the container floor is level,
         ≈ 0.25 m above the table. The ball pose is set by the rig at reset. -->
    <key name="home" qpos="0 0.698132 1.745329 0 -0.872665 0  0.6 0 0.27 1 0 0 0"
         ctrl="0 0.698132 1.745329 0 -0.872665 0"/>
  </keyframe>
</mujoco>
