"""The post-processor's and verifier's settings: the NACHI writer, the motion (zones, dwells, the cell's
signals), the extruder and screw-machining G-code, and the verifier's limits.

Each dataclass is the single home of its defaults (pipeline.settings binds the job.toml keys to
these fields); the modules that use them import them from here. Lengths in mm, speeds in mm/s,
times in s, pressures in Pa, temperatures in deg C.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot.exceptions import InputError

#: Paper V §4.1: the extruder's usual working (head) pressure, Pa.
HEAD_PRESSURE_PA = 20e6


#: Extruder controller dialects: what the handshake and drive commands are, and what each does there.
FIRMWARE = {
    "marlin": {
        "wait_for": "M226 P{pin} S{state}",
        "commands": (
            "M226 P<pin> S<state>: Marlin's G-code initiated pause, the queue waits until the input pin reads state",
            "M3 S<rpm> / M4 S<rpm> / M5: Marlin's spindle (SPINDLE_FEATURE, CUTTER_POWER_UNIT RPM): screw "
            "forward, reverse, stop",
            "M104/M109 S<degC> T<zone>: set / wait for a barrel zone's temperature (the zones as hotends)",
            "G1 E<mm3> F<mm3/min> (volumetric mode, M83 relative E, E in mm^3 of melt)",
        ),
    },
}


@dataclass(frozen=True)
class ExtruderSettings:
    """Screw-extruder controller settings. Temperatures in deg C per barrel zone (feed,
    transition, metering, nozzle), pressure in Pa, times in s. `firmware` names the dialect
    (FIRMWARE); `wait_for` overrides its wait-for-input command, with {pin} and {state}."""

    zone_temps: tuple[float, ...] = (160.0, 190.0, 215.0, 220.0)
    mode: str = "spindle"  # "spindle": M3 S<rpm> / M5; "volumetric": E = mm^3 of melt
    head_pressure: float = HEAD_PRESSURE_PA
    enable_pin: int = 11  # controller input wired to the robot's extruder enable output
    firmware: str = "marlin"
    wait_for: str | None = None
    max_rpm: float = 300.0
    retract_s: float = 0.3  # suck-back: the screw reversed this long after each segment (0: none)
    # the screw following the robot (postproc.bead): the melt flow's first-order response time (s,
    # PROVISIONAL: a placeholder for a pellet screw, measure it by a step in rpm), the steps' length in
    # the ramps (s), a new step where the command moves by this fraction of the cruise flow, and the
    # length at each start and stop (mm) the bead check leaves out (the robot leaves and reaches rest there)
    response_s: float = 0.3
    step_s: float = 0.025
    step_tolerance: float = 0.01
    bead_edge_mm: float = 3.0

    def __post_init__(self) -> None:
        if self.firmware not in FIRMWARE:
            raise InputError(
                f"extruder firmware {self.firmware!r}: robohm writes the dialect of {', '.join(sorted(FIRMWARE))}"
            )
        if self.mode not in ("spindle", "volumetric"):
            raise InputError(f"extruder mode must be 'spindle' or 'volumetric', got {self.mode!r}")
        if not self.zone_temps or any(not (0 < t < 450) for t in self.zone_temps):
            raise InputError(f"barrel zone temperatures must be in (0, 450) deg C, got {self.zone_temps}")
        if self.wait_for is not None and ("{pin}" not in self.wait_for or "{state}" not in self.wait_for):
            raise InputError("extruder wait_for must contain {pin} and {state}")
        if not (np.isfinite(self.max_rpm) and 0 < self.max_rpm <= 2000):
            raise InputError(f"extruder max_rpm must be in (0, 2000] rpm, got {self.max_rpm!r}")
        for name, lo, hi in (
            ("response_s", 0.001, 30.0),
            ("step_s", 0.005, 5.0),
            ("step_tolerance", 0.0, 0.5),
            ("bead_edge_mm", 0.0, 1000.0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and lo <= v <= hi):
                raise InputError(f"extruder {name} = {v!r}: expected a number in {lo:g}..{hi:g}")

    @property
    def wait_command(self) -> str:
        """The wait-for-input command with {pin} and {state}."""
        return self.wait_for or FIRMWARE[self.firmware]["wait_for"]


@dataclass(frozen=True)
class MachiningSettings:
    """Screw machining: mode "wrap" (rotary A axis: G1 X A Z, inverse-time feed G93 if asked)
    or "helical" (thread milling, G2 with P turns about Z); mm, mm/min, rpm."""

    mode: str = "wrap"
    tool: int = 3
    tool_diameter: float = 6.0
    spindle_rpm: float = 3000.0
    feed: float = 300.0  # mm/min roughing
    finish_feed: float = 150.0
    depth_per_pass: float = 2.5
    finish_stock: float = 0.2
    step_deg: float = 10.0  # wrap mode: A increment along the flight
    stepover: float = 0.75  # axial step between passes, fraction of the cutter's cut width
    safe_clearance: float = 5.0
    inverse_time: bool = True

    def __post_init__(self) -> None:
        if self.mode not in ("wrap", "helical"):
            raise InputError(f"machining mode must be 'wrap' or 'helical', got {self.mode!r}")
        ranges = {
            "tool_diameter": (0.5, 100.0),
            "spindle_rpm": (1.0, 60000.0),
            "feed": (1.0, 20000.0),
            "finish_feed": (1.0, 20000.0),
            "depth_per_pass": (0.05, 50.0),
            "step_deg": (0.1, 90.0),
            "stepover": (0.05, 1.0),
            "safe_clearance": (0.0, 500.0),
        }
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and lo <= v <= hi):
                raise InputError(f"machining {name} = {v!r}: expected a number in {lo:g}..{hi:g}")
        if not 0 <= self.finish_stock < self.depth_per_pass:
            raise InputError("finish_stock must be >= 0 and below depth_per_pass")


@dataclass(frozen=True)
class NachiSettings:
    """Writer settings. Zones map to accuracy levels A=1..8 by the robot model's accuracy_mm (the
    zone each level blends within, robot TOML [motion]); smoothing SM follows the level (SM = (A-1)//2)."""

    number: int = 1
    chunk_steps: int = 2000
    callp_style: str = "plain"  # "plain": CALLP 2, "bracket": CALLP [002]
    joint_speed_pct: float = 10.0  # R= of joint moves, percent of the maximum
    accel: int = 0  # AC=
    tool: int = 1  # H=
    conf_codes: dict = field(default_factory=dict)  # branch label -> CONF=dddd (UNCERTAIN digits)
    job: str = ""
    date: str | None = None  # only when the user asks: outputs are byte-identical by default
    header: tuple[str, ...] = ()  # provenance lines (job hash, units, tools, placement, siblings) as comments

    def __post_init__(self) -> None:
        if not 0 <= self.number <= 9999:
            raise InputError(f"program number must be 0..9999, got {self.number}")
        if self.chunk_steps < 10:
            raise InputError(f"chunk_steps must be at least 10, got {self.chunk_steps}")
        if self.callp_style not in ("plain", "bracket"):
            raise InputError(f"callp_style must be 'plain' or 'bracket', got {self.callp_style!r}")
        if not 0 < self.joint_speed_pct <= 100:
            raise InputError(f"joint_speed_pct must be in (0, 100], got {self.joint_speed_pct}")


@dataclass(frozen=True)
class CellSignals:
    """Which controller I/O means what in this cell (per-cell settings, not hard-coded)."""

    extruder_enable: int = 11  # output: screw extruder runs while ON
    ink_enable: int = 12  # output: ink valve
    laser_enable: int = 13  # output: laser / spindle of the deposition head
    spindle_enable: int = 14  # output: machining spindle
    extruder_ready: int | None = None  # input the robot waits for before a deposit segment (None: no wait)


@dataclass(frozen=True)
class MotionSettings:
    """How a Toolpath becomes motion: zones (mm), dwell times (s) and the tool's spin reference."""

    work_zone_mm: float = 1.0  # blending inside work segments
    travel_zone_mm: float = 10.0  # blending of travel moves
    prime_s: float = 0.5  # dwell after switching the tool on, before the first work move
    retract_s: float = 0.3  # dwell after switching it off
    x_ref: tuple[float, float, float] = (1.0, 0.0, 0.0)  # tool x is this, projected off the tool axis
    reorient_deg: float = 10.0  # travel moves turning the tool axis more than this are joint moves
    q_start: tuple[float, ...] | None = None  # joints (deg) the robot starts from: picks the IK branch
    compensate_deflection: bool = False  # command targets whose loaded pose (the tool's weight) is the plan


@dataclass(frozen=True)
class VerifySettings:
    """Verification limits: degrees, mm, and the allowed fraction of each joint's max speed."""

    margin_deg: float = 0.5
    max_step_deg: float = 30.0
    sample_mm: float = 10.0
    sample_deg: float = 5.0
    # joint targets are printed to 0.001 deg: at this arm's 2.4 m reach that alone moves the TCP
    # by up to ~0.04 mm; Cartesian targets are printed to 0.001 mm
    path_tolerance_mm: float = 0.05
    speed_fraction: float = 1.0
    max_tcp_speed_mm_s: float = 2000.0  # S= above this is refused (a placeholder for the arm's rated TCP speed)
    tools: tuple[int, ...] = (1,)  # the H= tool numbers the cell has
    # singularity margins, on every target and interpolated sample: DH theta5 from 0/180 deg,
    # wrist centre from the J1 axis, elbow from stretched/folded
    min_wrist_deg: float = 5.0
    min_shoulder_mm: float = 50.0
    min_elbow_deg: float = 5.0
    allow_singularities: bool = False  # True: singular points are warnings, not problems
    # the cell: flange -> TCP (4x4) by tool number H (empty: the robot model's own tool for every H),
    # programs a CALLP may name that belong to the cell (the tool change), and its collision queries
    tool_tcp: dict = field(default_factory=dict, compare=False)
    external_programs: tuple[int, ...] = ()
    tool_change_home: tuple[float, ...] | None = None  # joint moves there are tool changes, not points of the plan
    # the tool change's confirm: the operator's input (mode "pause") or the cell's program (mode "callp")
    tool_change_mode: str = "pause"
    tool_change_input: int | None = None
    tool_change_s: float = 0.0  # one tool change's time in the cycle time (the cell's [tool_change] seconds)
    collisions: object = field(default=None, compare=False)
    # the cell's tools: each tool number's enable output, and what its working end does while it is on
    # (robot.collision's NO_WORK, BEAD, SURFACE, STOCK)
    tool_outputs: dict = field(default_factory=dict, compare=False)
    tool_work: dict = field(default_factory=dict, compare=False)
    # the tools' weights: (mass kg, centre of mass mm in the flange frame) by tool number H; with a plan,
    # the loaded arm (robot.deflection) is re-simulated. compensated_deflection: the targets were moved
    # so that the loaded TCP is the plan, which it must then be within max_loaded_error_mm
    tool_load: dict = field(default_factory=dict, compare=False)
    compensated_deflection: bool = False
    max_loaded_error_mm: float = 0.1

    def __post_init__(self) -> None:
        for name in (
            "margin_deg",
            "max_step_deg",
            "sample_mm",
            "sample_deg",
            "path_tolerance_mm",
            "speed_fraction",
            "max_tcp_speed_mm_s",
            "min_wrist_deg",
            "min_shoulder_mm",
            "min_elbow_deg",
            "max_loaded_error_mm",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"verification setting {name} = {v!r}: expected a finite number >= 0")
        if self.sample_mm <= 0 or self.sample_deg <= 0 or self.max_step_deg <= 0:
            raise InputError("verification settings sample_mm, sample_deg and max_step_deg must be above 0")
        if not self.tools or not all(isinstance(h, int) and h >= 0 for h in self.tools):
            raise InputError(f"verification setting tools = {self.tools!r}: expected tool numbers >= 0")
