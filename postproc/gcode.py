"""G-code: the screw extruder synced to the robot, the screw's own machining, and CNC paths.

Extruder sync (documented in each file's header): the robot program switches the extruder
enable output (SETM O<n>,1 / ,0) around every deposit segment and moves at a constant TCP
speed inside it; the extruder controller waits for that input to go high, runs the screw at
the segment's rpm (or feeds the segment's melt volume as E in volumetric mode), and stops
when the input drops. Segment k here is the k-th work segment of the NACHI program.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.post import comment_text
from postproc.screw import Melt, Screw
from robot.exceptions import InputError
from slicing.toolpath import DEPOSIT, TRAVEL, Toolpath


@dataclass(frozen=True)
class ExtruderSettings:
    """Screw-extruder controller settings. Temperatures in deg C per barrel zone (feed,
    transition, metering, nozzle), pressure in Pa, times in s. `wait_for` is the firmware's
    wait-for-input command with {pin} and {state} (Marlin M226 by default; RepRapFirmware
    users may put their own)."""

    zone_temps: tuple[float, ...] = (160.0, 190.0, 215.0, 220.0)
    mode: str = "spindle"  # "spindle": M3 S<rpm> / M5; "volumetric": E = mm^3 of melt
    head_pressure: float = 10e6
    enable_pin: int = 11  # controller input wired to the robot's extruder enable output
    wait_for: str = "M226 P{pin} S{state}"
    max_rpm: float = 300.0
    prime_s: float = 0.0  # dwell after starting the screw (the robot program dwells too)
    retract_s: float = 0.3  # suck-back: the screw reversed this long after each segment (0: none)

    def __post_init__(self) -> None:
        if self.mode not in ("spindle", "volumetric"):
            raise InputError(f"extruder mode must be 'spindle' or 'volumetric', got {self.mode!r}")
        if not self.zone_temps or any(not (0 < t < 450) for t in self.zone_temps):
            raise InputError(f"barrel zone temperatures must be in (0, 450) deg C, got {self.zone_temps}")
        if "{pin}" not in self.wait_for or "{state}" not in self.wait_for:
            raise InputError("extruder wait_for must contain {pin} and {state}")


@dataclass(frozen=True)
class DepositSegment:
    """One deposit segment: points a..b-1 of the path, its length (mm), speed (mm/s), flow."""

    index: int
    start: int
    stop: int
    length_mm: float
    speed_mm_s: float
    flow_mm3_s: float
    rpm: float

    @property
    def duration_s(self) -> float:
        return self.length_mm / self.speed_mm_s

    @property
    def volume_mm3(self) -> float:
        return self.flow_mm3_s * self.duration_s


def deposit_segments(
    path: Toolpath,
    track_width: float,
    layer_height: float,
    screw: Screw,
    settings: ExtruderSettings,
    melt: Melt = Melt(),
) -> list[DepositSegment]:
    """Deposit segments with their bead flow = track width x layer height x TCP speed, and rpm."""
    if not (track_width > 0 and layer_height > 0):
        raise InputError("track width and layer height must be positive (mm)")
    d = np.concatenate([[0.0], np.linalg.norm(np.diff(path.points, axis=0), axis=1)])
    out = []
    for kind, a, b in path.segments():
        if kind != DEPOSIT:
            continue
        a = max(a, 1)
        length = float(d[a:b].sum())
        if length <= 0:
            continue
        # a segment runs at one TCP speed: its time-weighted mean (robot-side speeds are constant)
        speed = float(length / (d[a:b] / path.speed[a:b]).sum())
        flow = track_width * layer_height * speed
        rpm = screw.rpm_for_flow(flow, settings.head_pressure, melt, settings.max_rpm)
        out.append(DepositSegment(len(out), a, b, length, speed, flow, rpm))
    return out


def extruder_gcode(
    path: Toolpath,
    track_width: float,
    layer_height: float,
    screw: Screw = Screw(),
    settings: ExtruderSettings = ExtruderSettings(),
    melt: Melt = Melt(),
    job: str = "",
) -> str:
    """Extruder G-code in step with the robot program of the same path (see the module doc)."""
    segs = deposit_segments(path, track_width, layer_height, screw, settings, melt)
    s = settings

    def wait(state):
        return s.wait_for.format(pin=s.enable_pin, state=state)

    lines = [
        f"; robohm screw-extruder program{(' for ' + comment_text(job)) if job else ''}",
        f"; screw D {screw.diameter:.2f} mm, L/D {screw.ld_ratio:g}, metering depth {screw.metering_depth:.2f} mm, "
        f"head pressure {s.head_pressure / 1e6:.1f} MPa",
        f"; handshake: each segment waits for input {s.enable_pin} ON ({wait(1)}), set by the robot's",
        "; extruder enable output, runs the screw, and stops when the input goes OFF again.",
        f"; {len(segs)} deposit segments, bead {track_width:g} x {layer_height:g} mm, mode {s.mode}",
        "G21 ; mm",
        "M83 ; relative E" if s.mode == "volumetric" else "; spindle-style screw drive (M3/M5)",
    ]
    for zone, t in enumerate(s.zone_temps):
        lines.append(f"M104 S{t:.0f} T{zone} ; barrel zone {zone}")
    for zone, t in enumerate(s.zone_temps):
        lines.append(f"M109 S{t:.0f} T{zone} ; wait for zone {zone}")
    for g in segs:
        lines.append(
            f"; segment {g.index}: points {g.start}..{g.stop - 1}, {g.length_mm:.2f} mm at {g.speed_mm_s:.2f} mm/s, "
            f"{g.flow_mm3_s:.2f} mm3/s, {g.duration_s:.2f} s"
        )
        lines.append(f"{wait(1)} ; wait for the robot")
        if s.mode == "spindle":
            lines.append(f"M3 S{g.rpm:.3f}")
            if s.prime_s > 0:
                lines.append(f"G4 P{s.prime_s * 1000:.0f} ; prime")
            lines.append(f"{wait(0)} ; until the robot ends the segment")
            lines.append("M5")
            if s.retract_s > 0:
                lines.append(f"M4 S{g.rpm:.3f} ; suck-back")
                lines.append(f"G4 P{s.retract_s * 1000:.0f}")
                lines.append("M5")
        else:
            lines.append(f"G1 E{g.volume_mm3:.3f} F{g.flow_mm3_s * 60.0:.3f} ; melt volume at the bead rate")
            lines.append(f"{wait(0)}")
    lines += ["M5", *(f"M104 S0 T{z}" for z in range(len(s.zone_temps))), "; end", ""]
    return "\n".join(lines)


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
            "safe_clearance": (0.0, 500.0),
        }
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and lo <= v <= hi):
                raise InputError(f"machining {name} = {v!r}: expected a number in {lo:g}..{hi:g}")
        if not 0 <= self.finish_stock < self.depth_per_pass:
            raise InputError("finish_stock must be >= 0 and below depth_per_pass")


def _passes(screw: Screw, s: MachiningSettings) -> list[tuple[str, float]]:
    """(label, depth cap) of each pass: roughing steps, then the finishing pass at full depth."""
    rough_to = screw.feed_depth - s.finish_stock
    caps = list(np.arange(s.depth_per_pass, rough_to, s.depth_per_pass)) + [rough_to]
    return [(f"roughing {k + 1}", float(c)) for k, c in enumerate(caps)] + [("finishing", float("inf"))]


def screw_machining_gcode(screw: Screw = Screw(), settings: MachiningSettings = MachiningSettings()) -> str:
    """G-code cutting the progressive screw's flight channel (varying pitch and root depth).

    Coordinates: X along the screw axis from the feed end (wrap mode) or Z (helical mode);
    the radial coordinate is the cutter tip's distance from the screw axis.
    """
    s = settings
    R = screw.diameter / 2.0
    lines = [
        "; robohm: progressive screw flight (Paper V Table 2.1 does the same on the shop's 5-axis CNC)",
        f"; D {screw.diameter:.3f} mm, L {screw.length:.3f} mm, "
        f"sections {', '.join(f'{v:.2f}' for v in screw.section_lengths)} mm,",
        f"; pitches {', '.join(f'{p:.3f}' for p in screw.pitch)} mm, "
        f"depth {screw.feed_depth:.3f} -> {screw.metering_depth:.3f} mm",
        f"; mode {s.mode}, tool T{s.tool} D{s.tool_diameter:g}",
        "G21 G90 G17",
        f"M6 T{s.tool}",
        f"S{s.spindle_rpm:.0f} M3",
    ]
    if s.mode == "wrap":
        lines.append("; wrap: X axial (mm), A rotation (deg), Z cutter tip radius (mm)")
        lines.append(f"G0 Z{R + s.safe_clearance:.3f}")
        lines.append("G0 X0.000 A0.000")
        turns_total = float(screw.turns_at(screw.length))
        n = int(np.ceil(turns_total * 360.0 / s.step_deg))
        a = np.linspace(0.0, turns_total * 360.0, n + 1)
        x = _x_of_turns(screw, a / 360.0)
        full = screw.depth_at(x)
        for label, cap in _passes(screw, s):
            depth = np.minimum(full, cap)
            z = R - depth
            feed = s.finish_feed if label == "finishing" else s.feed
            lines.append(f"; {label}")
            lines.append(f"G0 X{x[0]:.3f} A{a[0]:.3f}")
            lines.append(f"G1 Z{z[0]:.3f} F{feed:.1f}")
            moves = np.column_stack([x[1:], a[1:], z[1:]])
            if s.inverse_time:
                # G93: F is 1/minutes for each move; the flight's helical length at the cut radius over the feed
                seg = np.hypot(np.diff(x), np.pi * 2.0 * np.minimum(z[1:], z[:-1]) * np.diff(a) / 360.0)
                inv = feed / np.maximum(seg, 1e-9)
                lines.append("G93")
                lines.extend(
                    "G1 X%.3f A%.3f Z%.3f F%.3f" % (xx, aa, zz, ff)
                    for (xx, aa, zz), ff in zip(moves.tolist(), inv.tolist())
                )
                lines.append("G94")
            else:
                lines.extend("G1 X%.3f A%.3f Z%.3f" % tuple(m) for m in moves.tolist())
            lines.append(f"G0 Z{R + s.safe_clearance:.3f}")
            lines.append("G0 A0.000 ; unwind")
    else:
        lines.append("; helical: Z along the screw axis; the cutter centre follows the flight in quarter-turn G2 arcs")
        rt = s.tool_diameter / 2.0
        for label, cap in _passes(screw, s):
            feed = s.finish_feed if label == "finishing" else s.feed
            lines.append(f"; {label}")
            lines.append(f"G0 X{R + rt + s.safe_clearance:.3f} Y0.000 Z0.000")
            theta, z, r_now = 0.0, 0.0, None
            for sec in range(3):
                p = screw.pitch[sec]
                z_a, z_b = screw.section_starts[sec], screw.section_starts[sec + 1]
                total = 2.0 * np.pi * (z_b - z_a) / p
                k = int(np.ceil(total / (np.pi / 2.0) - 1e-9))
                dth = total / k
                for _ in range(k):
                    z_end = z + p * dth / (2.0 * np.pi)
                    r = R - min(float(screw.depth_at(0.5 * (z + z_end))), cap) + rt
                    if r_now is None or abs(r - r_now) > 1e-9:  # radial step at the current angle
                        lines.append(f"G1 X{_f(r * np.cos(theta))} Y{_f(-r * np.sin(theta))} F{feed:.1f}")
                        r_now = r
                    t2 = theta + dth
                    lines.append(
                        f"G2 X{_f(r * np.cos(t2))} Y{_f(-r * np.sin(t2))} Z{_f(z_end)} "
                        f"I{_f(-r * np.cos(theta))} J{_f(r * np.sin(theta))} F{feed:.1f}"
                    )
                    theta, z = t2, z_end
            lines.append(
                f"G1 X{_f((R + rt + s.safe_clearance) * np.cos(theta))} "
                f"Y{_f(-(R + rt + s.safe_clearance) * np.sin(theta))} ; out of the channel"
            )
            lines.append(f"G0 X{R + rt + s.safe_clearance:.3f} Y0.000")
            lines.append("G0 Z0.000")
    lines += ["M5", "M30", ""]
    return "\n".join(lines)


def _f(v: float, decimals: int = 4) -> str:
    """A coordinate with fixed decimals and no negative zero."""
    return f"{round(float(v), decimals) + 0.0:.{decimals}f}"


def _x_of_turns(screw: Screw, turns: np.ndarray) -> np.ndarray:
    """Axial position (mm) reached after `turns` flight turns (inverse of Screw.turns_at)."""
    s = screw.section_starts
    p = np.asarray(screw.pitch)
    done = np.concatenate([[0.0], np.cumsum(np.diff(s) / p)])
    k = np.clip(np.searchsorted(done, turns, side="right") - 1, 0, 2)
    return np.minimum(s[k] + (turns - done[k]) * p[k], screw.length)


def cnc_gcode(
    path: Toolpath, spindle_rpm: float = 8000.0, tool: int = 1, feed_scale: float = 60.0, safe_z: float | None = None
) -> str:
    """Plain CNC G-code for a path: travel as G0, machine (and other work) moves as G1 with
    F = speed x 60 (mm/min). Points in the path's frame, mm."""
    if len(path) == 0:
        raise InputError("cnc_gcode: the path is empty")
    lines = ["; robohm machining path", "G21 G90 G17", f"M6 T{tool}", f"S{spindle_rpm:.0f} M3"]
    if safe_z is not None:
        lines.append(f"G0 Z{safe_z:.3f}")
    p = (np.round(path.points, 4) + 0.0).tolist()
    rapid = (path.kind == TRAVEL) | (np.arange(len(path)) == 0)
    feed = (path.speed * feed_scale).tolist()
    lines.extend(
        ("G0 X%.4f Y%.4f Z%.4f" % tuple(xyz)) if r else ("G1 X%.4f Y%.4f Z%.4f F%.1f" % (*xyz, f))
        for xyz, r, f in zip(p, rapid.tolist(), feed)
    )
    lines += ["M5", "M30", ""]
    return "\n".join(lines)
