"""Every number of the simulated workcell: sizes, clearances, thresholds, friction, randomisation.

One place, one line of reason each (issue "The simulated workcell"). Units: SI (m, kg, N, s, rad).
Positions of fixtures are in the *fixture frame* (origin on the table top under the motor axis,
z up); world positions follow from the fixture pose drawn for the trial.

Success criteria and failure reasons (measured at the parts, never compared with a demonstration)
--------------------------------------------------------------------------------------------------
Per skill: success (physical check at the end of the trial) -> failure reasons

* grasp_gear, pick_shaft, pick_peg: part lifted >= ``LIFT_MIN`` above its rest height and
  pressed by both finger pads with >= ``HOLD_MIN_FORCE`` (friction grasp, no weld)
  -> ``not_grasped``, ``dropped``.
* mount_gear: gear key inside the tunnel, at its end (``MOUNT_END_TOL``), seat latch pushed
  past ``MOUNT_LATCH_CLICK`` -> ``off_tunnel``, ``jammed``, ``not_seated``.
* insert_shaft: shaft tip in the hole down to the plunger (``SHAFT_DEPTH_TOL``), click plunger
  pushed past ``SHAFT_CLICK_DONE`` -> ``not_inserted``, ``no_click``.
* slide_peg: peg around the shaft (``PEG_ATTACH_TOL``), keys past the chamfered rib tops
  (``PEG_ENGAGED_BELOW``: teeth engaged),
  washer pushed past ``PEG_LATCH_CLICK`` -> ``not_attached``, ``teeth_not_aligned``,
  ``not_pushed_down``.
* press_pcb: press force at the board (``PCB_FORCE_WINDOW`` moving average) never above
  ``PCB_DAMAGE_FORCE``; all pins seated (``PCB_SEAT_TOL``); every press within
  ``PCB_SITE_TOL`` of a press site -> ``board_damaged``, ``pins_not_seated``, ``missed_pin``.

Forceful mechanisms (why force matters)
---------------------------------------
* Press-fits, clicks and latches are slide joints with *frictionloss* (Coulomb breakaway): the
  part moves only while the force pushing it exceeds the friction, so a pose-only command that
  ends at the seated pose (force ``K * remaining travel``, ~1 N at K = 400 N/m) cannot seat it.
  MuJoCo's noslip post-solver (``NOSLIP_ITERATIONS``) removes the creep of the soft friction
  constraint; light sliders get stiff limits (``LIMIT_SOLREF``), armature and damping.
* The PCB is two rigid segments (one per press site) on such joints, so each site seats
  separately (a 2 mm board bends by its 3 mm of travel).

Randomisation of a trial (``np.random.default_rng(seed)``; values recorded in ``task.info``)
-------------------------------------------------------------------------------------------
* fixture (motor base) pose: x, y ~ U(+-``JITTER_FIXTURE_XY``), yaw ~ U(+-``JITTER_FIXTURE_YAW``)
* loading-area part pose: x, y ~ U(+-``JITTER_PART_XY``), yaw ~ U(+-``JITTER_PART_YAW``)
* part in the hand (forceful skills): x, y ~ U(+-``JITTER_GRASP_XY``),
  yaw ~ U(+-``JITTER_GRASP_YAW``)
* shaft teeth angle (slide_peg): U(+-``PEG_TEETH_ANGLE_RANGE``); in no task frame (unseen)
* sliding friction of parts and fixtures: U(``FRICTION_RANGE``)
* breakaway forces (pins, click, latches): nominal x U(1 +- ``BREAKAWAY_SPREAD``)
* wrist F/T sensor noise std: U(``FT_NOISE_FORCE``) N, U(``FT_NOISE_TORQUE``) Nm
* perceived task frames (every frame but ``robot``): the true pose moved by a registration
  error of the trial's perception level (:data:`PERCEPTION`), drawn from a stream of its own
  (``np.random.default_rng([seed, PERCEPTION_STREAM])``) so that every other draw, and so the
  scene, is the same at every level
* the plant (the robot's deviation from the controller's model) at the trial's plant level
  (:data:`PLANT`): link masses and centres, the controller's friction amplitudes and payload
  estimate, standard normals of a stream of their own (``default_rng([seed, PLANT_STREAM])``);
  nothing at ``ideal``
* initial robot pose: TCP xyz + U(+-``JITTER_START_XY``), yaw + U(+-``JITTER_START_YAW``); the
  joint configuration is found by IK started from Q_HOME + U(+-``JITTER_POSTURE``) per joint and
  becomes the controller's null-space posture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ------------------------------------------------------------------------------------------
# Physics options: the settings that gave physical insertion (the book's Implementation notes,
# "Physics and contacts")
# ------------------------------------------------------------------------------------------
TIMESTEP = 1e-3  #: 1 kHz physics = 1 kHz impedance control, as on a Franka.
IMPRATIO = 10.0  #: frictional-to-normal impedance ratio: less slip of grasps and press-fits.
NOSLIP_ITERATIONS = 3  #: >= 2 removes the creep of frictionloss (press-fits, clicks) and grasps.
SOLVER_ITERATIONS = 100  #: Newton iterations cap (converges in a few; cap only for safety).
PART_SOLREF = (0.004, 1.0)  #: stiff contacts on parts/fixtures: ~0.1 mm penetration at 50 N.
PART_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)  #: impedance reaches 0.99 within 1 mm.
PART_SOLMIX = 100.0  #: part solref/solimp dominate the mix with the softer robot geoms.
LIMIT_SOLREF = (0.002, 1.0)  #: stiff joint/tendon limits for light bodies (plunger, PCB, latches).
LIMIT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)  #: same impedance curve as part contacts.
LATCH_ARMATURE = 0.05  #: kg; added inertia of light sliders, keeps them stable at 1 ms steps.
LATCH_DAMPING = 2.0  #: N s/m; viscous damping of sliders (grease), stops bouncing at the limits.

# ------------------------------------------------------------------------------------------
# Workcell (world frame: table top at z = 0, robot base at the origin)
# ------------------------------------------------------------------------------------------
TABLE_SIZE = (1.3, 1.2, 0.04)  #: table top slab [m] (x, y, thickness).
TABLE_CENTER_XY = (0.35, 0.0)  #: the robot stands near the back edge of the table.
TABLE_HEIGHT = 0.75  #: the floor is this far below the table top.
ASSEMBLY_XY = (0.55, 0.0)  #: nominal fixture position in front of the robot (assembly area).
LOADING_XY = (0.50, 0.25)  #: nominal loading area (parts to pick) to the robot's left.
MOTOR_BASE_SIZE = (0.165, 0.146)  #: motor footprint [m] (paper: 16.5 x 14.6 x 15 cm motor).
CASING_TOP = 0.08  #: height of the casing's top face above the table [m].
FRICTION_FIXTURE = 0.5  #: nominal sliding friction of machined aluminium/steel (scaled per trial).
FRICTION_RANGE = (0.35, 0.65)  #: per-trial sliding friction of parts and fixtures.
TORSIONAL_FRICTION = 0.002  #: m; small spin friction of parts (condim 4 on grasps only).

# ------------------------------------------------------------------------------------------
# Parts (paper Sec. VI-A sizes)
# ------------------------------------------------------------------------------------------
GEAR_RADIUS = 0.0575  #: spur gear 11.5 x 11.5 cm.
GEAR_HEIGHT = 0.037  #: 3.7 cm in total: disc + hub.
GEAR_DISC_HEIGHT = 0.022  #: toothed disc.
GEAR_HUB_RADIUS = 0.019  #: hub, grasped by the fingers (3.8 cm < 8 cm max opening).
GEAR_BORE_RADIUS = 0.013  #: opening for the shaft and the peg (peg radius 12 mm + 1 mm).
GEAR_KEY_SIZE = (0.010, 0.030, 0.012)  #: "metal bottom": key under the gear (x, y, z) [m].
GEAR_KEY_X = 0.035  #: key offset from the gear axis (runs in the tunnel, clear of the hole).
GEAR_MASS = 0.30  #: kg (plastic gear with metal key).

SHAFT_RADIUS = 0.008  #: drive shaft 1.6 x 1.6 x 15 cm (round, rounded ends: capsule).
SHAFT_LENGTH = 0.15  #: total length including the rounded ends.
SHAFT_MASS = 0.23  #: kg (steel, 16 mm x 150 mm).

PEG_OUTER_RADIUS = 0.012  #: peg 2.4 x 2.4 x 10.2 cm: a sleeve slid between shaft and gear.
PEG_LENGTH = 0.102  #: 10.2 cm.
PEG_WALL_INNER = 0.0108  #: wall inner radius: clears the rib corners (9.96 mm) + key play.
PEG_KEY_INNER = 0.0084  #: inward keys reach 0.4 mm from the shaft core (attach within 1 mm).
PEG_KEY_HALF_WIDTH = 0.0031  #: key half width (tangential).
PEG_KEY_HEIGHT = 0.030  #: keys run along the lower 3 cm of the bore.
PEG_N_KEYS = 4  #: inline teeth: 4 keys in the peg, 4 ribs on the shaft, in between.
PEG_N_WALL = 16  #: wall segments of the sleeve (16-gon).
PEG_MASS = 0.06  #: kg.

PCB_SIZE = (0.156, 0.075, 0.002)  #: PCB 15.6 x 7.5 x 0.2 cm.
PCB_MASS = 0.04  #: kg.

# ------------------------------------------------------------------------------------------
# Contact-rich fixtures and their thresholds
# ------------------------------------------------------------------------------------------
# insert_shaft: 1 mm clearance hole with chamfer and a click plunger at its bottom.
HOLE_RADIUS = SHAFT_RADIUS + 0.0005  #: 1 mm diametral clearance (paper: "tolerance ~1 mm").
HOLE_DEPTH = 0.045  #: the shaft goes 4.5 cm into the casing.
HOLE_SIDES = 12  #: the round hole is a 12-gon of boxes (inscribed radius HOLE_RADIUS).
HOLE_CHAMFER = 0.003  #: 45 deg chamfer, 3 mm wide: absorbs ~3 mm of lateral error.
SHAFT_CLICK_FORCE = 35.0  #: N; breakaway of the click plunger ("pushed with a LARGE force").
SHAFT_CLICK_TRAVEL = 0.003  #: plunger travel to the latched position.
SHAFT_CLICK_DONE = 0.0025  #: plunger displacement counted as "clicked".
SHAFT_DEPTH_TOL = 0.002  #: shaft tip within 2 mm of the (unpushed) plunger = inserted.
PLUNGER_MASS = 0.02  #: kg, the latch's sliding part.

# mount_gear: the gear key follows a tunnel in the casing top and is pushed into a light latch.
TUNNEL_WIDTH = 0.013  #: key 10 mm: 1.5 mm per side (jams beyond ~4 deg of yaw).
TUNNEL_DEPTH = 0.008  #: the key (12 mm) rides on the tunnel floor, the disc 4 mm above the top.
TUNNEL_LENGTH = 0.060  #: the key slides 6 cm - 3 cm = 3 cm along the tunnel.
TUNNEL_ENTRY_Y = -0.045  #: tunnel starts here (fixture y); the seat (gear axis) is at y = 0.
MOUNT_SLIDE = 0.030  #: the gear axis slides from y = -3 cm to y = 0 in the tunnel.
MOUNT_LATCH_FORCE = 6.0  #: N; breakaway of the seat latch ("light push to secure it").
MOUNT_LATCH_TRAVEL = 0.003  #: latch travel.
MOUNT_LATCH_CLICK = 0.0025  #: latch displacement counted as seated.
MOUNT_END_TOL = 0.003  #: key within 3 mm of the tunnel end = arrived.
MOUNT_LATCH_MASS = 0.02  #: kg.

# slide_peg: the peg's keys pass the shaft's ribs only when aligned, then push a light washer.
PEG_RIB_HALF_WIDTH = 0.0030  #: rib half width: +-5 deg of angular play between keys and ribs.
PEG_RIB_OUTER = 0.0095  #: ribs reach 9.5 mm (corners 9.96 mm): 1.1 mm of radial key overlap.
PEG_RIB_TOP = 0.060  #: rib tops above the casing top (the slide section is above them).
PEG_TEETH_TOL = np.deg2rad(5.0)  #: angular play of the teeth (from the geometry above).
PEG_TEETH_ANGLE_RANGE = np.deg2rad(30.0)  #: the shaft's teeth angle varies per trial.
# Chamfered teeth ends (ISO 4156 / DIN 5480 splines are chamfered to ease assembly): pointed
# 45 deg roofs, one box turned 45 deg about the radial axis on each rib top and key bottom.
PEG_RIB_ROOF = PEG_RIB_HALF_WIDTH  #: 45 deg roof over the rib's full width: ridge height [m].
PEG_KEY_ROOF = PEG_KEY_HALF_WIDTH  #: key bottoms pointed alike: a key on a flank slides to a gap.
PEG_ENGAGED_BELOW = PEG_RIB_ROOF + PEG_KEY_ROOF + 0.002  #: key tips past both roofs (+2 mm).
PEG_LATCH_FORCE = 5.0  #: N; breakaway of the retaining washer ("small force").
PEG_LATCH_TRAVEL = 0.002  #: washer travel.
PEG_LATCH_CLICK = 0.0016  #: washer displacement counted as pushed down.
PEG_LATCH_TOP = 0.006  #: washer top above the casing top (inside the gear's bore).
PEG_ATTACH_TOL = 0.001  #: peg axis within 1 mm of the shaft axis = attached (paper: 1 mm).
PEG_LATCH_MASS = 0.01  #: kg.

# press_pcb: three press-fit pins; two press sites; force window.
PCB_PINS = ((-0.062, 0.022), (-0.062, -0.022), (0.062, 0.0))  #: pin xy in the board frame.
PCB_SITES = ((-0.062, 0.0), (0.062, 0.0))  #: press sites: between pins 1-2, and over pin 3.
PCB_TRAVEL = 0.003  #: the board starts 3 mm above its seat (pin tips in the holes).
PCB_PIN_FORCE = 9.0  #: N per pin: press-fit breakaway (site 1 needs > 18 N, site 2 > 9 N).
PCB_SEAT_TOL = 0.0003  #: a pin is seated when within 0.3 mm of the bottom.
PCB_DAMAGE_FORCE = 65.0  #: N; filtered press force that cracks the board/solder joints.
PCB_FORCE_WINDOW = 0.020  #: s; damage = sustained overload: 20 ms average (seat impacts pass).
PCB_PRESS_DETECT = 5.0  #: N; a contact above this force is a "press" (its location is checked).
PCB_PRESS_GAP = 0.05  #: s; force dips shorter than this (bounces) belong to the same press.
PCB_SITE_TOL = 0.002  #: m; paper: the transition must not miss the pins (< 2 mm).
PCB_STANDOFF = 0.005  #: the seated board rests on 5 mm standoffs over the base top.
PCB_BASE_TOP = 0.06  #: top of the motor base under the PCB.

# pick skills
LIFT_MIN = 0.02  #: a pick succeeds if the part is >= 2 cm above its rest height ...
HOLD_MIN_FORCE = 1.0  #: ... with both pads pressing on it with >= 1 N (held, not resting).
DROP_HEIGHT = 0.005  #: lifted above this once but not held at the end = "dropped".
RACK_HOLE_DEPTH = 0.03  #: shaft and peg stand in 3 cm deep holes of the loading rack.
RACK_CLEARANCE = 0.001  #: radial clearance of the rack holes.
PEDESTAL_RADIUS = 0.022  #: the gear rests on a pedestal, its key hanging beside it.
PEDESTAL_HEIGHT = 0.03

# ------------------------------------------------------------------------------------------
# Randomisation (see module docstring)
# ------------------------------------------------------------------------------------------
JITTER_FIXTURE_XY = 0.004  #: +-4 mm: where the fixture stands (told via PERCEPTION).
JITTER_FIXTURE_YAW = np.deg2rad(3.0)  #: +-3 deg.
JITTER_PART_XY = 0.008  #: +-8 mm: loosely placed parts in the loading area.
JITTER_PART_YAW = np.deg2rad(10.0)  #: +-10 deg.
JITTER_GRASP_XY = 0.0005  #: +-0.5 mm: part in the hand (within the chamfers).
JITTER_GRASP_YAW = np.deg2rad(1.0)  #: +-1 deg (inside the tunnel's 4 deg).
JITTER_START_XY = 0.01  #: +-1 cm of the initial TCP position (x, y, z).
JITTER_START_YAW = np.deg2rad(3.0)  #: +-3 deg of the initial TCP yaw.
JITTER_POSTURE = 0.05  #: rad; null-space posture jitter of the initial configuration.
BREAKAWAY_SPREAD = 0.1  #: +-10 % part-to-part spread of press-fit and click forces.
FT_NOISE_FORCE = (0.05, 0.3)  #: N; range of the F/T force noise std (ATI FT45 class).
FT_NOISE_TORQUE = (0.002, 0.01)  #: Nm; range of the F/T torque noise std.
SETTLE = 0.3  #: s simulated after the skill's duration T before the check.

#: Nominal skill durations [s] (paper Table I).
DURATION = {
    "grasp_gear": 1.2,
    "mount_gear": 4.8,
    "pick_shaft": 1.3,
    "insert_shaft": 5.7,
    "pick_peg": 2.0,
    "slide_peg": 5.3,
    "press_pcb": 6.0,
}

# ------------------------------------------------------------------------------------------
# Disturbances (Fig. 7) and their documented limits
# ------------------------------------------------------------------------------------------
PUSH_MAX_FORCE = 30.0  #: N; largest external push on the end effector accepted by the checks.
PUSH_MAX_DURATION = 1.0  #: s; longest push window.
CONTACT_DISTURBANCE_MAX = 20.0  #: N; largest lift/push along z during contact.

# ------------------------------------------------------------------------------------------
# Robot geometry used by the scenes and the oracle
# ------------------------------------------------------------------------------------------
FINGER_TIP_BELOW_TCP = 0.0095  #: fingertip pads end 9.5 mm beyond the TCP (URDF pad boxes).
PAD_HALF_HEIGHT = 0.00925  #: pads span +-9.25 mm about the TCP along the hand axis.

# ------------------------------------------------------------------------------------------
# Perception: what the methods are told about the part poses (DESIGN section 11)
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PerceptionLevel:
    """The registration error of perceived task frames at one level of perception.

    Per trial and per perceived frame (every task frame but ``robot``, which the robot's own
    encoders give), the perceived pose is the true pose moved by ``(dx, dy, dz)`` in the world
    and turned by ``dyaw`` about the world's vertical through the frame's origin, each a normal
    draw of standard deviation ``sigma_xy`` (dx, dy), ``sigma_z`` and ``sigma_yaw``. No roll or
    pitch error: the fixtures stand on the table, whose plane is measured once. The error is
    fixed for the trial (a registration, not sensor noise). ``source`` says where the numbers
    come from.
    """

    name: str
    sigma_xy: float  #: m, per horizontal axis
    sigma_z: float  #: m
    sigma_yaw: float  #: rad
    source: str

    def scaled(self) -> np.ndarray:
        """The standard deviations ``(sigma_xy, sigma_xy, sigma_z, sigma_yaw)``."""
        return np.array([self.sigma_xy, self.sigma_xy, self.sigma_z, self.sigma_yaw])


#: Perception levels by name. The draws are standard normals scaled by the level, so one seed
#: gives the same error direction at every level (common random numbers across levels).
PERCEPTION: dict[str, PerceptionLevel] = {lv.name: lv for lv in (
    PerceptionLevel("exact", 0.0, 0.0, 0.0,
                    "no error: the true poses (unit tests, and the scene's own checks)"),
    PerceptionLevel("calibrated", 0.0003, 0.0002, np.deg2rad(0.2),
                    "fixtures located in the cell and registered once by touching reference "
                    "features with the robot (Panda pose repeatability +-0.1 mm, datasheet; a "
                    "three-point touch-up leaves a few tenths of a mm and ~0.2 deg), as in the "
                    "paper's cell, whose part poses did not change (Sec. VI-B)"),
    PerceptionLevel("camera", 0.0015, 0.001, np.deg2rad(1.0),
                    "fiducial or RGB-D registration of a fixture at 0.5-1 m: about 1-2 mm and "
                    "1 deg (issue 12; the error the paper's perception lacked, Sec. VI-C)"),
    PerceptionLevel("camera2x", 0.003, 0.002, np.deg2rad(2.0),
                    "twice the camera level: a poorly calibrated camera (robustness margin)"),
)}
#: The level of the paper's pages, of ``lfd evaluate``, ``lfd run`` and the sweeps.
DEFAULT_PERCEPTION = "calibrated"
#: Second entropy word of the perception stream (``default_rng([seed, PERCEPTION_STREAM])``).
PERCEPTION_STREAM = 0x70657263  # "perc"
#: Frames that are perceived, in the order of their draws (the same order in every task, so a
#: frame's error does not depend on which other frames the skill has).
PERCEIVED_FRAMES = ("global", "object")


def perception_level(name: str) -> PerceptionLevel:
    """The :class:`PerceptionLevel` called ``name``; ``ValueError`` naming the known ones."""
    try:
        return PERCEPTION[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown perception level {name!r}; known: "
                         f"{', '.join(PERCEPTION)}") from None


# ------------------------------------------------------------------------------------------
# Plant: the simulated robot is not the controller's model (DESIGN section 11, issue 13)
# ------------------------------------------------------------------------------------------
#: Bodies of the robot whose inertial parameters the plant levels perturb (the arm's links and
#: the hand; the hand is below the wrist sensor, whose calibration uses the plant's true mass).
PLANT_BODIES = tuple(f"panda_link{i}" for i in range(1, 8)) + ("panda_hand",)


@dataclass(frozen=True)
class PlantLevel:
    """How the simulated robot (MuJoCo, the *plant*) differs from the controller's model of it
    (Pinocchio from the same URDF, :class:`lfd.sim.robot.PinocchioPanda`).

    Joint friction, in the plant only
        The identified sigmoid friction of Gaz et al. (RA-L 2019,
        :data:`lfd.sim.robot.JOINT_FRICTION`, :class:`lfd.sim.robot.JointFriction`) times
        ``friction_scale``, applied at every 1 ms step as ``qfrc_applied = -tau_f(qdot)`` from
        the joint velocities at the start of the step (explicit: its slope at rest, at most
        ~2 Nm s/rad times ``friction_scale``, is far inside the stability limit 2 I / dt of the
        0.05-0.1 kg m^2 armatures). The sigmoid is a smooth fit to motion data and vanishes at
        rest by construction; a harmonic drive does not: it holds a breakaway torque. That part
        is MuJoCo's ``frictionloss`` (an exact Coulomb constraint, with stiction; the scenes'
        noslip iterations keep it from creeping) of ``stiction`` times the sigmoid's smaller
        Coulomb level per joint (:meth:`lfd.sim.robot.JointFriction.coulomb`), scaled alike.
    The controller's friction compensation
        The controller adds ``compensation`` times the identified sigmoid to its torques (a
        Franka user's friction feed-forward from the published model), each joint's amplitude
        wrong by a factor ``1 + sigma_friction_model z_i``: the stiction is not compensated
        (no model of it is published).
    Inertial parameters
        The plant's link and hand masses are the URDF's (which are those identified by Gaz et
        al., tables VIII-IX of their supplementary material) times ``1 + sigma_mass z``, the
        centres of mass moved by ``sigma_com z`` per axis (inertia tensors scaled with the mass);
        the controller keeps the URDF's. Only combinations of them are identifiable (the base
        parameters): the individual values retrieved are one feasible set among many.
    The held part
        At ``ideal`` the plant compensates its weight exactly (MuJoCo ``gravcomp``, as a
        ``setLoad`` with the truth). At the other levels the part weighs on the arm and the
        controller's model carries it as a load (:meth:`lfd.sim.robot.PinocchioPanda.add_payload`)
        of mass ``m (1 + sigma_payload_mass z)`` and centre moved by ``sigma_payload_com z`` per
        axis: a payload estimated from a CAD model or a rough identification. The wrist F/T
        sensor still measures the truth (its calibration uses the plant's hand and part).

    Every ``z`` is a standard normal of the trial's plant stream
    (``default_rng([seed, PLANT_STREAM])``, :func:`lfd.sim.tasks.common.plant_draws`), so every
    other draw, and so the scene, is the same at every level, and one seed gives the same error
    directions at every level (common random numbers). ``ideal`` (all zero) is today's plant,
    bit for bit. ``source`` says where the numbers come from.
    """

    name: str
    friction_scale: float  #: x the identified sigmoid, in the plant
    stiction: float  #: frictionloss = this x friction_scale x the sigmoid's smaller Coulomb level
    compensation: float  #: x the identified sigmoid, fed forward by the controller
    sigma_friction_model: float  #: relative std of the controller's amplitude per joint
    sigma_mass: float  #: relative std of the plant's link and hand masses
    sigma_com: float  #: m, std of the plant's centres of mass per axis
    sigma_payload_mass: float  #: relative std of the controller's estimate of the part's mass
    sigma_payload_com: float  #: m, std of its estimate of the part's centre per axis
    source: str

    @property
    def ideal(self) -> bool:
        """The plant is the controller's own model (no change to today's simulation)."""
        return (self.friction_scale == 0 and self.compensation == 0 and self.sigma_mass == 0
                and self.sigma_com == 0 and not self.payload_model)

    @property
    def payload_model(self) -> bool:
        """The held part weighs on the arm and the controller carries an estimate of it."""
        return self.name != "ideal"


_IDENTIFIED = dict(
    stiction=0.5, compensation=1.0, sigma_friction_model=0.2, sigma_mass=0.05,
    sigma_com=0.005, sigma_payload_mass=0.1, sigma_payload_com=0.005)

#: Plant levels by name (:class:`PlantLevel`).
PLANT: dict[str, PlantLevel] = {lv.name: lv for lv in (
    PlantLevel("ideal", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
               "the plant is the controller's model (unit tests; the results before issue 13)"),
    PlantLevel("identified", 1.0, **_IDENTIFIED,
               source="a real Panda as identified by Gaz et al. (RA-L 2019): their sigmoid "
                      "friction (phi1 0.3-1.3 Nm) in the plant and, with each joint's "
                      "amplitude off by 20 % (1 sd; the spread between their successive "
                      "published fits), in the controller's feed-forward; stiction at rest "
                      "half the sigmoid's Coulomb level (0.06-0.35 Nm; an assumption: the "
                      "sigmoid has none); masses 5 % and centres 5 mm (1 sd) from the URDF's; "
                      "the part's mass 10 % and centre 5 mm off in the controller's load"),
    PlantLevel("identified2x", 2.0, **_IDENTIFIED,
               source="twice the identified friction in the plant (a worn or cold joint; the "
                      "robustness margin), the controller's feed-forward unchanged"),
)}
#: The plant of ``lfd evaluate``, ``lfd run`` and the sweeps.
DEFAULT_PLANT = "identified"
#: The plant the demonstrations are recorded on (:func:`lfd.sim.datasets.generate_demos`): the
#: Table I dataset stays the one the paper's pages learn from (issue 14 keeps it), and the
#: simulated teacher's hand (a 600 N/m spring on the hand in teaching mode) models a person who
#: feels and overcomes the joints' friction, not the arm's own response to it.
RECORDING_PLANT = "ideal"
#: Second entropy word of the plant stream (``default_rng([seed, PLANT_STREAM])``).
PLANT_STREAM = 0x706C6E74  # "plnt"


def plant_level(name: str) -> PlantLevel:
    """The :class:`PlantLevel` called ``name``; ``ValueError`` naming the known ones."""
    try:
        return PLANT[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown plant level {name!r}; known: {', '.join(PLANT)}") from None
