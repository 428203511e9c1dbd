"""The `pouring` rig (thesis §1.4.2, §3.4.2, §4.4.2, Fig. 1.5).

The RX60-like arm (:mod:`lfd_nodes.sim.arm`) holds a PET bottle strapped
to a V-block under its wrist F/T sensor, the bottle axis across the tool
axis, upright at home. A glass stands at a fixed place on the table
(``models/pouring_scene.xml``). Turning the wrist (``joint_6``, about the
horizontal tool axis) tilts the bottle towards the glass; once the free
surface of the liquid rises above the lip the liquid leaves, flies to the
glass and the load on the sensor falls. The thesis's bottle (1 l) held tiny
metallic spheres standing in for a fluid; it poured four 100 ml drinks from
a full bottle, rotating further for each (§4.4.2), and also a larger bottle
of the same shape (Fig. 4.10(b)): rig parameter ``bottle``, ``"1l"`` or
``"1.5l"``.

Physical model (numbers in :mod:`lfd_nodes.sim.bottle` and below)
------------------------------------------------------------------
* Bottle: inner shape = cylinder + conical shoulder + neck (1 l: Ø 80 mm,
  0.25 m inner height, brim-full 1016 ml; 1.5 l: Ø 90 mm, 0.29 m, 1508 ml;
  the same Ø 21.8 mm mouth). PET shell 0.3 mm (1380 kg/m³): 25 g and 33 g
  (NOMINAL; true values differ by the seeded unit tolerance of
  :class:`~lfd_nodes.sim.arm.ArmParams`).
* Liquid: density :attr:`PouringParams.content_density` (nominal 1000 kg/m³,
  water-like; the true density of this unit differs by
  ``density_tolerance``, drawn from ``unit_seed`` like the other true
  masses). Quasi-static: the liquid is the part of the bottle below a
  horizontal free surface (:class:`~lfd_nodes.sim.bottle.FluidTable`, tabulated
  over tilt × fill). Every tick (:meth:`PouringRig._task_before_step`) the
  rig reads the bottle's orientation, looks up the free surface, centroid
  and inertia, integrates the outflow (explicit Euler, dt = 1 ms) and
  writes the liquid's mass, centre of mass and inertia (``body_mass``,
  ``body_ipos``, ``body_inertia``, ``body_iquat``) into the body
  ``content`` welded to the bottle, before ``mj_step``: the F/T sensor sees
  the load fall as the bottle empties and its centre of mass move as the
  bottle turns. ``mj_setConst`` is not needed for that (the dynamics and
  the sensor read these arrays directly; what it derives from them, e.g.
  ``body_subtreemass`` and ``dof_M0``, nothing in this rig uses), and it
  would cost ≈ 7 µs a tick; it is not called.
* Outflow: ``Q = C_d·√(2g)·∫√d dA`` over the wetted part of the mouth
  (:func:`~lfd_nodes.sim.bottle.opening_flow`: the orifice law element-wise,
  a circular weir at small heads, Torricelli when submerged), C_d = 0.6.
  Zero while the surface is below the lip.
* Stream: each tick's outflow is a parcel leaving the lowest point of the
  lip with the lip's own velocity plus the mean outflow speed
  ``Q/(C_d·A_wet)`` along the neck axis, falling ballistically (g only, no
  drag) to the height of the glass rim. It lands in the glass if it crosses
  the rim plane inside the rim, else it is spilled on the table. While in
  flight it is in neither the bottle nor the glass. Liquid above the
  glass's brim overflows and is counted as spilled.
* Not modelled: sloshing and the lag of the surface behind fast tilts, the
  air entering the neck (glugging), the stream's reaction force
  (ρ·Q·v ≲ 0.05 N), the liquid's own rotation (its inertia is that of the
  frozen region).

Measured with this rig (``bench/bench_sim_pouring.py``): lip angle of the
1 l bottle 58.5° full (1000 ml), 73.0° at 900 ml, 78.0° at 800, 80.9° at
700, 83.4° at 600 ml (the thesis's four drinks: the emptier, the further
it turns); pour rate at 800 ml 0 ml/s 1° below the lip angle, 2, 6, 13,
33, 60, 104 ml/s at 1, 2, 3, 5, 7, 10° past it; a scripted pour (800 ml,
0.6 rad/s to 85°, hold 2 s, back) puts 93 ml in the glass, and the
vertical force changes by the poured m·g to 0.01 %; the stream flies
≈ 0.2 s (≈ 20 ml in flight at 100 ml/s). Cost (CPU time per tick): the
plain arm rig 37 µs, this rig 54 µs idle and 84 µs while pouring (fluid
update ≈ 12 µs, the outflow quadrature ≈ 15 µs), ≥ 12× real time at 1 kHz
for the physics alone.

Initial condition: ``{"fill_ml": V}`` (0 ≤ V ≤ brim-full; default: 1000 ml
in the 1 l bottle, 1500 ml in the 1.5 l one), optionally with ``"q"``
(joint angles, as for every arm rig). The glass is empty at every reset.

Ground truth (:meth:`PouringRig.ground_truth`): ``volumes`` =
``[bottle_ml, glass_ml, in_flight_ml]`` (a 3-vector, so the sim node
publishes it as a PointStamped whose x, y, z are in MILLILITRES, not
metres), ``pour`` = ``[outflow_ml_per_s, head_over_lip_mm, spilled_ml]``
(likewise), ``glass`` (3, rim centre, m), ``bottle`` (7, pose of the bottle
frame: origin at the inner bottom centre, z along the axis towards the
mouth) and ``tool``. Events: ``pour_start`` (liquid starts to leave the
bottle) and ``pour_end`` (no outflow for :data:`POUR_END_QUIET_S` and the
stream has landed) with ``ml`` (what reached the glass during that pour),
``spilled_ml`` and ``bottle_ml``; ``glass_overflow`` once when the glass is
full.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .arm import MODELS_DIR, ArmParams, ArmRig, BodyInertia
from .bottle import (BOTTLES, DISCHARGE_COEFFICIENT, GRAVITY, I_SS, I_SX, I_XX, I_YY,
                     NOMINAL_FILL_ML, S_C, SURFACE, X_C, BottleShape, fluid_table,
                     opening_flow, shell_inertia)

POURING_SCENE = MODELS_DIR / "pouring_scene.xml"
BOTTLE_GRIPPER = MODELS_DIR / "bottle_gripper.xml"

# NOMINAL gripper inertial, equal to bottle_gripper.xml (a test checks it).
NOMINAL_GRIPPER = BodyInertia(mass=0.254, com=(0.0, 0.0, 0.0185),
                              inertia=(8.9e-5, 9.8e-5, 1.15e-4))
PET_DENSITY = 1380.0        # kg/m³, PET (handbook value)
PET_WALL = 0.0003           # m, wall of a 1 l PET water bottle (≈ 0.25-0.35 mm): ASSUMED
WATER_DENSITY = 1000.0      # kg/m³
POUR_END_QUIET_S = 0.3      # s without outflow before a pour counts as ended
ML = 1e6                    # ml per m³
# The bottle frame in the gripper (= ft_sensor) frame: bottle z along -x of
# the sensor, bottle x along the tool axis: a -90° rotation about y.
_BOTTLE_QUAT = (math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0)


@dataclass(frozen=True)
class PouringParams(ArmParams):
    """Parameters of the `pouring` rig: those of the arm plus

    Attributes
    ----------
    bottle : ``"1l"`` or ``"1.5l"`` (:data:`~lfd_nodes.sim.bottle.BOTTLES`).
    content_density : kg/m³, NOMINAL density of the content (default
        water-like 1000).
    density_tolerance : relative; true density = nominal·(1+u),
        u ~ U(-tol, tol), drawn once per unit (``unit_seed``).
    """

    bottle: str = "1l"
    content_density: float = WATER_DENSITY
    density_tolerance: float = 0.02

    def __post_init__(self):
        super().__post_init__()
        if self.bottle not in BOTTLES:
            raise ValueError(f"bottle must be one of {sorted(BOTTLES)}, got {self.bottle!r}")
        v = self.content_density
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (100.0 <= v <= 20000.0):
            raise ValueError(f"content_density must be in [100, 20000] kg/m³, got {v!r}")
        v = self.density_tolerance
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 <= v < 0.5):
            raise ValueError(f"density_tolerance must be a number in [0, 0.5), got {v!r}")


def nominal_bottle(shape: BottleShape) -> BodyInertia:
    """NOMINAL inertia of the empty bottle (PET shell) in the bottle frame."""
    mass, com, inertia = shell_inertia(shape, PET_WALL, PET_DENSITY)
    return BodyInertia(mass=round(mass, 5), com=(0.0, 0.0, com), inertia=inertia)


def _add_bottle(spec: mujoco.MjSpec, shape: BottleShape, inertia: BodyInertia) -> None:
    """Add the bodies ``bottle`` (strapped to the V-block of ``gripper``) and
    ``content`` (welded to it, its inertial rewritten by the rig), with
    visual geoms of ``shape`` and a site ``bottle_lip`` at the mouth centre."""
    seat = spec.site("bottle_seat").pos
    bottle = spec.body("gripper").add_body(
        name="bottle", pos=[shape.grasp_height, 0.0, seat[2] + shape.body_radius],
        quat=list(_BOTTLE_QUAT))
    bottle.explicitinertial = True
    bottle.mass = inertia.mass
    bottle.ipos = list(inertia.com)
    bottle.inertia = list(inertia.inertia)
    visual = dict(type=mujoco.mjtGeom.mjGEOM_CYLINDER, contype=0, conaffinity=0,
                  density=0.0, rgba=[0.8, 0.9, 0.95, 0.35])
    R, r = shape.body_radius, shape.neck_radius
    bottle.add_geom(name="bottle_body", size=[R, shape.body_height / 2, 0],
                    pos=[0, 0, shape.body_height / 2], **visual)
    steps = 4
    dh = shape.shoulder_height / steps
    for k in range(steps):
        radius = float(shape.radius_at(shape.body_height + (k + 0.5) * dh))
        bottle.add_geom(name=f"bottle_shoulder_{k}", size=[radius, dh / 2, 0],
                        pos=[0, 0, shape.body_height + (k + 0.5) * dh], **visual)
    neck_base = shape.body_height + shape.shoulder_height
    bottle.add_geom(name="bottle_neck", size=[r, shape.neck_height / 2, 0],
                    pos=[0, 0, neck_base + shape.neck_height / 2], **visual)
    strap = dict(visual, rgba=[0.2, 0.2, 0.25, 1.0])
    bottle.add_geom(name="bottle_strap", size=[R + 0.001, 0.010, 0],
                    pos=[0, 0, shape.grasp_height], **strap)
    bottle.add_site(name="bottle_lip", pos=[0, 0, shape.height], size=[0.003, 0, 0])
    content = bottle.add_body(name="content")
    content.explicitinertial = True
    content.mass = 1e-3           # placeholder; the rig writes the liquid every tick
    content.ipos = [0.0, 0.0, 0.01]
    content.inertia = [1e-7, 1e-7, 1e-7]


@dataclass
class _Parcel:
    """The outflow of one tick, in flight from the lip."""

    arrival_tick: int
    volume: float        # m³
    into_glass: bool


class PouringRig(ArmRig):
    """The arm pouring from a bottle into a glass (rig ``"pouring"``)."""

    name = "pouring"
    SCENE = POURING_SCENE
    PAYLOAD = (BOTTLE_GRIPPER, "gripper")
    params_class = PouringParams

    @property
    def shape(self) -> BottleShape:
        return BOTTLES[self.params.bottle]

    @property
    def nominal_payload(self) -> dict:
        """The gripper and the EMPTY bottle (what a calibration is told;
        the liquid is the load the task is about)."""
        return {"gripper": NOMINAL_GRIPPER, "bottle": nominal_bottle(self.shape)}

    # -- model ------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        spec = super()._build_spec()
        _add_bottle(spec, self.shape, nominal_bottle(self.shape))
        return spec

    def _configure_model(self) -> None:
        m = self.model
        self._table = fluid_table(self.shape)
        self._bottle = int(m.body("bottle").id)
        self._content = int(m.body("content").id)
        inner = m.geom("glass_inner")
        mujoco.mj_kinematics(m, self.data)
        self._rim = self.data.site("glass_rim").xpos.copy()
        self._glass_radius = float(inner.size[0])
        self._glass_capacity = math.pi * inner.size[0] ** 2 * 2.0 * inner.size[1]
        self._density = self.params.content_density

    def _perturb_extra(self, rng: np.random.Generator) -> None:
        tol = self.params.density_tolerance
        self._density = self.params.content_density * (1.0 + rng.uniform(-tol, tol))

    @property
    def true_density(self) -> float:
        """kg/m³, the TRUE density of this unit's content (tests/evaluation only)."""
        return self._density

    # -- task -------------------------------------------------------------
    def _task_reset(self, initial_condition, rng: np.random.Generator) -> dict:
        ic = {} if initial_condition is None else initial_condition
        if not isinstance(ic, dict):
            raise ValueError(f"initial_condition must be a dict or None, got {initial_condition!r}")
        unknown = sorted(set(ic) - {"fill_ml", "q"})
        if unknown:
            raise ValueError(f"initial_condition has unknown key(s) {unknown}; known: ['fill_ml', 'q']")
        capacity_ml = self._table.capacity * ML
        fill = ic.get("fill_ml", NOMINAL_FILL_ML[self.params.bottle])
        if (isinstance(fill, bool) or not isinstance(fill, (int, float))
                or not (0.0 <= fill <= capacity_ml)):
            raise ValueError(f"initial_condition fill_ml must be in [0, {capacity_ml:.0f}] ml "
                             f"for the {self.params.bottle} bottle, got {fill!r}")
        self._volume = fill / ML
        self._initial = self._volume
        self._glass = 0.0
        self._spilled = 0.0
        self._in_flight = 0.0
        self._parcels = collections.deque()
        self._outflow = 0.0
        self._head = -1.0
        self._pouring = False
        self._quiet = 0
        self._overflowed = False
        self._pour_glass0 = self._pour_spilled0 = 0.0
        mujoco.mj_kinematics(self.model, self.data)
        self._lip_prev = None
        self._update_fluid(advance=False)
        return {"fill_ml": float(fill), "bottle": self.params.bottle}

    def _task_before_step(self) -> None:
        self._update_fluid(advance=True)

    def _update_fluid(self, advance: bool) -> None:
        """The fluid at the current kinematics: outflow over one tick (when
        ``advance``), then the liquid's inertial written into ``content``."""
        d, shape = self.data, self.shape
        R = d.xmat[self._bottle].reshape(3, 3)
        ux, uy, uz = R[2, 0], R[2, 1], R[2, 2]      # world up in bottle axes
        sin_t = math.hypot(ux, uy)
        tilt = math.atan2(sin_t, uz)
        if sin_t > 1e-9:
            ex, ey = -ux / sin_t, -uy / sin_t         # towards the low side
        else:
            ex, ey = 1.0, 0.0
        row = self._table.lookup(tilt, self._volume)
        depth_centre = row[SURFACE] - shape.height * uz
        self._head = depth_centre + shape.neck_radius * sin_t
        lip = d.xpos[self._bottle] + R @ (shape.neck_radius * ex, shape.neck_radius * ey, shape.height)
        lip_velocity = np.zeros(3) if self._lip_prev is None else (lip - self._lip_prev) / self.dt
        self._lip_prev = lip
        q = 0.0
        if advance and self._head > 0.0 and self._volume > 0.0:
            q, wet_area = opening_flow(depth_centre, sin_t, shape.neck_radius)
            out = min(q * self.dt, self._volume)
            if out > 0.0:
                self._volume -= out
                speed = q / (DISCHARGE_COEFFICIENT * wet_area) if wet_area > 0.0 else 0.0
                self._launch(out, lip, lip_velocity + speed * R[:, 2])
        if advance:
            self._outflow = q
        self._write_content(row, ex, ey)

    def _launch(self, volume: float, lip: np.ndarray, velocity: np.ndarray) -> None:
        """One tick's outflow, ballistic from the lip to the glass rim's plane."""
        drop = lip[2] - self._rim[2]
        vz = velocity[2]
        if drop >= 0.0:
            t = (vz + math.sqrt(vz * vz + 2.0 * GRAVITY * drop)) / GRAVITY
        else:
            t = 0.0          # the lip is below the rim: it lands where it is
        land_x = lip[0] + velocity[0] * t - self._rim[0]
        land_y = lip[1] + velocity[1] * t - self._rim[1]
        into_glass = math.hypot(land_x, land_y) <= self._glass_radius
        arrival = self.ticks + 1 + int(round(t / self.dt))
        self._parcels.append(_Parcel(arrival, volume, into_glass))
        self._in_flight += volume

    def _write_content(self, row: np.ndarray, ex: float, ey: float) -> None:
        """The liquid's mass, centroid and principal inertia into ``content``
        (body frame = bottle frame; see :class:`~lfd_nodes.sim.bottle.FluidTable`
        for the columns)."""
        m, cid = self.model, self._content
        mass = self._density * self._volume
        x_c = row[X_C]
        m.body_mass[cid] = mass
        m.body_ipos[cid] = (x_c * ex, x_c * ey, row[S_C])
        a, c, b = row[I_XX], row[I_SS], row[I_SX]     # in-plane tensor on (e, axis)
        phi = 0.5 * math.atan2(2.0 * b, a - c)
        mean, radius = 0.5 * (a + c), math.hypot(0.5 * (a - c), b)
        cp, sp = math.cos(phi), math.sin(phi)
        # principal axes: p1 = cos φ·e + sin φ·axis, p2 = -sin φ·e + cos φ·axis, p3 = e × axis
        frame = np.array([[cp * ex, -sp * ex, ey],
                          [cp * ey, -sp * ey, -ex],
                          [sp, cp, 0.0]])
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, frame.reshape(-1))
        m.body_iquat[cid] = quat
        m.body_inertia[cid] = (mass * (mean + radius), mass * (mean - radius), mass * row[I_YY])

    def _task_after_step(self) -> None:
        parcels = self._parcels
        while parcels and parcels[0].arrival_tick <= self.ticks:
            p = parcels.popleft()
            self._in_flight -= p.volume
            if p.into_glass:
                self._glass += p.volume
            else:
                self._spilled += p.volume
        if not parcels:
            self._in_flight = 0.0          # no rounding residue once all has landed
        if self._glass > self._glass_capacity:
            self._spilled += self._glass - self._glass_capacity
            self._glass = self._glass_capacity
            if not self._overflowed:
                self._overflowed = True
                self._events.append({"event": "glass_overflow", "t": self.time})
        if self._outflow > 0.0:
            self._quiet = 0
            if not self._pouring:
                self._pouring = True
                self._pour_glass0, self._pour_spilled0 = self._glass, self._spilled
                self._events.append({"event": "pour_start", "t": self.time,
                                     "bottle_ml": float(self._volume * ML)})
        elif self._pouring:
            self._quiet += 1
            if self._quiet * self.dt >= POUR_END_QUIET_S and not parcels:
                self._pouring = False
                self._events.append({
                    "event": "pour_end", "t": self.time,
                    "ml": float((self._glass - self._pour_glass0) * ML),
                    "spilled_ml": float((self._spilled - self._pour_spilled0) * ML),
                    "bottle_ml": float(self._volume * ML)})

    # -- what a watching person knows -------------------------------------
    def volumes(self) -> np.ndarray:
        """(3,) ml: ``[bottle, glass, in flight]``."""
        return np.array([self._volume, self._glass, self._in_flight]) * ML

    @property
    def spilled_ml(self) -> float:
        """ml that missed the glass or overflowed it."""
        return self._spilled * ML

    @property
    def outflow_ml_per_s(self) -> float:
        """ml/s leaving the bottle during the last tick."""
        return self._outflow * ML

    def tilt(self) -> float:
        """rad, angle between the bottle axis and the upward vertical."""
        R = self.data.xmat[self._bottle].reshape(3, 3)
        return math.atan2(math.hypot(R[2, 0], R[2, 1]), R[2, 2])

    def lip_angle(self, fill_ml: float | None = None) -> float:
        """rad, the tilt at which ``fill_ml`` (default: the current content)
        reaches the lip."""
        volume = self._volume if fill_ml is None else fill_ml / ML
        return self._table.lip_angle(volume)

    def content_inertia(self) -> BodyInertia:
        """The liquid now: mass (kg), centroid (bottle frame, m) and principal
        moments (kg·m², axes ``model.body_iquat`` of ``content``)."""
        cid = self._content
        return BodyInertia(mass=float(self.model.body_mass[cid]),
                           com=tuple(float(x) for x in self.model.body_ipos[cid]),
                           inertia=tuple(float(x) for x in self.model.body_inertia[cid]))

    def ground_truth(self) -> dict:
        """``volumes`` (3, ml: bottle, glass, in flight), ``pour`` (3:
        outflow ml/s, head over the lip mm, spilled ml), ``glass`` (3, rim
        centre, m), ``bottle`` (7, pose), ``tool`` (7, sensor pose)."""
        truth = super().ground_truth()
        truth["volumes"] = self.volumes()
        truth["pour"] = np.array([self._outflow * ML, self._head * 1e3, self._spilled * ML])
        truth["glass"] = self._rim.copy()
        quat = self.data.xquat[self._bottle]
        truth["bottle"] = np.concatenate((self.data.xpos[self._bottle], quat[1:], quat[:1]))
        return truth
