<!--
  The `ball_in_box` payload (thesis §1.4.1, Fig. 1.4): a plastic container on
  an aluminium bracket under the F/T sensor; the steel ball is a free body
  of ball_in_box_scene.xml. Attached to `ft_sensor_body` by
  lfd_nodes/sim/ball_in_box.py with its frame = the `ft_sensor` frame.

  Frames. `box_adapter` turns the sensor frame (z along the tool axis) into
  the box frame: x along the tool axis (away from the robot), y to the
  left, z up when the tool axis is horizontal (the rig's home pose). The
  container's origin is its mount point (back wall, outer face, half
  height); its floor centre (inner) is at (0.104, 0, -0.028).

  Geometry (m): inner 0.200 (x) × 0.140 (y) × 0.060 (z), walls and floor
  4 mm polypropylene. The hole is in the LEFT wall (+y), centred at mid
  length, at floor level: a square opening of side 0.0216 = 1.08 × the
  ball's 0.020 m diameter (clearance 8 %, thesis §4.3.3: "the hole is only
  slightly larger than the ball").

  Inertials are NOMINAL and equal lfd_nodes.sim.ball_in_box.NOMINAL_ADAPTER
  / NOMINAL_CONTAINER (a test checks it); they were computed by MuJoCo
  from the geoms with aluminium 2700 kg/m³ and polypropylene 900 kg/m³,
  rounded. The rig perturbs them once, from its unit_seed.

  Compliant mount: the container hangs on three hinges at its mount point
  (pitch about y = vertical bending, yaw about z = lateral bending, roll
  about x = torsion), each a spring-damper. Stiffness k = I·(2π f)² with I
  the container+ball inertia about the hinge axis:
    pitch  f = 7.5 Hz (thesis §3.4.1 fundamental), I = 4.67e-3 kg·m² → k = 10.4 N·m/rad,
           raised to 10.6 so the MEASURED mode (tap, ball at the floor centre,
           nominal masses) is 7.5 Hz; with the ball at a wall it is 6.9-7.8 Hz
    yaw    f ≈ 10 Hz,  I = 5.27e-3 kg·m² → k = 20.8 N·m/rad
    roll   f ≈ 14 Hz,  I = 9.14e-4 kg·m² → k = 7.07 N·m/rad
  damping c = 2ζ·sqrt(k·I) with ζ = 0.04 (lightly damped plastic, an
  assumption). The pitch spring is pre-bent (springref, set by the rig at
  start-up) so the floor is level at home under the nominal load.
-->
<mujoco model="ball_box">
  <compiler angle="degree"/>
  <default>
    <!-- torsional friction 2e-5 m and rolling friction 5e-6 m: the ball's
         Hertzian contact patch and Tabor's rolling hysteresis (see
         ball_in_box_scene.xml; MuJoCo uses the larger of the two geoms') -->
    <default class="box_wall">
      <geom type="box" contype="1" conaffinity="1" density="0" condim="3"
            friction="0.3 2e-5 5e-6" solref="0.004 1" rgba="0.85 0.9 1.0 0.55"/>
    </default>
    <default class="mount">
      <joint type="hinge" limited="false" armature="0"/>
    </default>
  </default>
  <worldbody>
    <body name="box_adapter" euler="0 -90 0">
      <inertial pos="0.003 0 -0.0275" mass="0.0972" diaginertia="1.10e-4 8.13e-5 2.95e-5"/>
      <geom name="adapter_geom" type="box" size="0.003 0.03 0.05" pos="0.003 0 -0.0275"
            contype="0" conaffinity="0" density="0" rgba="0.7 0.72 0.75 1"/>
      <body name="container" pos="0.006 0 -0.045">
        <inertial pos="0.104 0 -0.0115" mass="0.26" diaginertia="8.7e-4 1.46e-3 2.11e-3"/>
        <joint name="mount_pitch" class="mount" axis="0 1 0" stiffness="10.6" damping="0.0178"/>
        <joint name="mount_yaw" class="mount" axis="0 0 1" stiffness="20.8" damping="0.0265"/>
        <joint name="mount_roll" class="mount" axis="1 0 0" stiffness="7.07" damping="0.0064"/>
        <geom name="box_floor" class="box_wall" size="0.104 0.074 0.002" pos="0.104 0 -0.030"/>
        <geom name="box_back" class="box_wall" size="0.002 0.074 0.03" pos="0.002 0 0.002"/>
        <geom name="box_front" class="box_wall" size="0.002 0.074 0.03" pos="0.206 0 0.002"/>
        <geom name="box_right" class="box_wall" size="0.1 0.002 0.03" pos="0.104 -0.072 0.002"/>
        <geom name="box_left_back" class="box_wall" size="0.0446 0.002 0.03" pos="0.0486 0.072 0.002"/>
        <geom name="box_left_front" class="box_wall" size="0.0446 0.002 0.03" pos="0.1594 0.072 0.002"/>
        <geom name="box_lintel" class="box_wall" size="0.0108 0.002 0.0192" pos="0.104 0.072 0.0128"/>
        <site name="box_floor_centre" pos="0.104 0 -0.028" size="0.003"/>
        <site name="box_hole" pos="0.104 0.072 -0.0172" size="0.003" rgba="1 0 0 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
