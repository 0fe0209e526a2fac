"""G-code: the screw extruder synced to the robot, the screw's own machining, and CNC paths.

Extruder sync (documented in each file's header): the robot program switches the extruder
enable output (SETM O<n>,1 / ,0) around every deposit segment, dwells its prime, and moves; the
extruder controller waits for that input to go high, then runs the screw in steps timed from that
edge to the robot's motion (postproc.bead: the refill of the last suck-back in the prime, then the
speeds that keep the bead's section as the robot speeds up, blends and slows; in volumetric mode
each step's melt volume as E), waits for the input to drop, and sucks back. Segment k here is the
k-th work segment of the NACHI program.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.bead import ScrewPlan, plan_screw
from postproc.post import comment_text
from postproc.screw import Melt, Screw
from postproc.settings import FIRMWARE, ExtruderSettings, MachiningSettings, MotionSettings
from robot.exceptions import InputError, PlanningError
from robot.trajectory import MotionLimits
from slicing.toolpath import DEPOSIT, MACHINE, MIN_WORK_MM, Toolpath


@dataclass(frozen=True)
class DepositSegment:
    """One deposit segment: points a..b-1 of the path, its length (mm), speed (mm/s), the layer
    cross-section it fills (mm^2: its material over its length) and flow (mm^3/s), screw rpm."""

    index: int
    start: int
    stop: int
    length_mm: float
    speed_mm_s: float
    flow_mm3_s: float
    rpm: float
    section_mm2: float = 0.0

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
    """Deposit segments with their flow (mm^3/s) and screw rpm.

    The volume balance (slicing.raster): each move fills width x layer height of the layer
    over its length (Toolpath.width: the track spacing between two neighbouring tracks, the
    bead's own width along a free edge); where the path does not say, the nominal spacing
    meta["spacing_mm"] (else the track width). A segment runs at one TCP speed and one screw
    speed: its flow is its material over its duration. PlanningError when the screw cannot
    deliver a segment's flow below settings.max_rpm.
    """
    if not (track_width > 0 and layer_height > 0):
        raise InputError("track width and layer height must be positive (mm)")
    d = np.concatenate([[0.0], np.linalg.norm(np.diff(path.points, axis=0), axis=1)])
    section = deposit_sections(path, track_width, layer_height)
    out = []
    for kind, a, b in path.segments():
        if kind != DEPOSIT:
            continue
        a = max(a, 1)
        length = float(d[a:b].sum())
        if length < MIN_WORK_MM:  # the robot would still switch the screw on for it: the two would fall out of step
            raise PlanningError(
                f"deposit segment {len(out)} (path points {a}..{b - 1}) is {length:.3g} mm long, too short to lay "
                "a bead (Toolpath.without_short_work drops such segments)"
            )
        # a segment runs at one TCP speed: its time-weighted mean (robot-side speeds are constant)
        duration = float((d[a:b] / path.speed[a:b]).sum())
        speed = length / duration
        volume = float(np.dot(section[a:b], d[a:b]))
        flow = volume / duration
        try:
            rpm = screw.rpm_for_flow(flow, settings.head_pressure, melt, settings.max_rpm)
        except PlanningError as exc:
            raise PlanningError(
                f"deposit segment {len(out)} (path points {a}..{b - 1}): {exc}; lower [process] speed_mm_s, "
                "the bead, or [extruder] head_pressure_mpa, or raise [extruder] max_rpm"
            ) from None
        out.append(DepositSegment(len(out), a, b, length, speed, flow, rpm, volume / (layer_height * length)))
    return out


def deposit_totals(segs: list[DepositSegment], melt: Melt = Melt()) -> dict:
    """Material and time of the deposit segments: volume (cm^3), mass (g, at the melt density), deposit time (s)."""
    volume = float(sum(g.volume_mm3 for g in segs))
    return {
        "volume_cm3": volume / 1000.0,
        "mass_g": volume * 1e-9 * melt.density * 1000.0,
        "deposit_s": float(sum(g.duration_s for g in segs)),
        "segments": len(segs),
        "max_rpm": max((g.rpm for g in segs), default=0.0),
        "max_flow_mm3_s": max((g.flow_mm3_s for g in segs), default=0.0),
        "material": melt.name,
    }


def material_text(volume_cm3: float, mass_g: float, name: str, ascii_only: bool = False) -> str:
    """An amount of material in shop units: kg and L from 1 kg, g and cm³ below (3 significant digits
    under 10), with its name, e.g. "238 kg (320 L) of LDPE", "0.372 g (0.5 cm³) of LDPE"."""
    cm3 = "cm3" if ascii_only else "cm³"

    def num(v: float) -> str:
        return f"{v:.3g}" if abs(v) < 10 else f"{v:,.0f}"

    if mass_g >= 1000.0:
        return f"{num(mass_g / 1000.0)} kg ({num(volume_cm3 / 1000.0)} L) of {name}"
    return f"{num(mass_g)} g ({num(volume_cm3)} {cm3}) of {name}"


def deposit_sections(path: Toolpath, track_width: float, layer_height: float) -> np.ndarray:
    """The section (mm^2) each move lays (N,): the layer width it fills (Toolpath.width, else the nominal
    spacing meta["spacing_mm"], else the track width) times the layer height."""
    nominal = float(path.meta.get("spacing_mm", track_width))
    return np.where(np.isnan(path.width), nominal, path.width) * layer_height


def screw_plan(
    path: Toolpath,
    track_width: float,
    layer_height: float,
    segments: list[DepositSegment],
    screw: Screw = Screw(),
    settings: ExtruderSettings = ExtruderSettings(),
    motion: MotionSettings = MotionSettings(),
    limits: MotionLimits | None = None,
    melt: Melt = Melt(),
) -> ScrewPlan:
    """The screw's commands for the path's deposit segments, following the robot's motion as its program
    runs it (robot.trajectory with limits: the robot model's; inside a segment the blend of the work zone
    at its accuracy level), with the suck-backs and their refills (postproc.bead)."""
    for g in segments:  # the program writes S= to 0.1 mm/s: a slower move would stand still
        slow = float(np.min(path.speed[g.start : g.stop]))
        if not np.round(slow, 1) > 0:
            raise InputError(
                f"deposit segment {g.index} (path points {g.start}..{g.stop - 1}) moves at {slow:g} mm/s: the robot "
                "program writes S= to 0.1 mm/s (S=0.0 would not move); raise [process] speed_mm_s to 0.05 or more"
            )
    lim = limits or MotionLimits.default()
    zone = float(lim.blend_zone(np.array([motion.work_zone_mm]))[0])
    top = float(screw.flow(settings.max_rpm, settings.head_pressure, melt))
    retract = settings.retract_s if settings.mode == "spindle" else 0.0  # volumetric: no suck-back
    return plan_screw(
        path.points,
        path.speed,
        [(g.start, g.stop, g.flow_mm3_s, g.volume_mm3) for g in segments],
        lim,
        zone,
        motion.prime_s,
        retract,
        settings.response_s,
        settings.step_s,
        settings.step_tolerance,
        settings.bead_edge_mm,
        top,
    )


def rpm_of_flows(screw: Screw, flows: np.ndarray, settings: ExtruderSettings, melt: Melt = Melt()) -> np.ndarray:
    """Screw speeds (rpm) delivering flows (mm^3/s, > 0) against the head pressure: the screw model
    (drag minus pressure flow, increasing in rpm) inverted on a fine table, capped at max_rpm."""
    grid = np.linspace(0.0, settings.max_rpm, 60001)
    table = screw.flow(grid, settings.head_pressure, melt)
    if not np.all(np.diff(table) > 0):  # a melt whose flow is not monotone in rpm: solve each one
        top = float(table[-1])
        return np.array(
            [screw.rpm_for_flow(min(f, top), settings.head_pressure, melt, settings.max_rpm) for f in flows]
        )
    return np.interp(flows, table, grid)


def extruder_gcode(
    path: Toolpath,
    track_width: float,
    layer_height: float,
    screw: Screw = Screw(),
    settings: ExtruderSettings = ExtruderSettings(),
    melt: Melt = Melt(),
    job: str = "",
    header: tuple[str, ...] = (),
    segments: list[DepositSegment] | None = None,
    motion: MotionSettings = MotionSettings(),
    limits: MotionLimits | None = None,
    plan: ScrewPlan | None = None,
) -> str:
    """Extruder G-code in step with the robot program of the same path (see the module doc): per
    segment the screw's steps timed to the robot's motion (postproc.bead). header: lines (the job's
    provenance) written as comments after the title; segments: the path's deposit_segments and plan:
    its screw_plan, when already computed."""
    segs = deposit_segments(path, track_width, layer_height, screw, settings, melt) if segments is None else segments
    if plan is None:
        plan = screw_plan(path, track_width, layer_height, segs, screw, settings, motion, limits, melt)
    s = settings
    f_d, f_p = screw.shape_factors()

    def wait(state):
        return s.wait_command.format(pin=s.enable_pin, state=state)

    bead = plan.bead_after
    lines = [
        f"; robohm screw-extruder program{(' for ' + comment_text(job)) if job else ''}",
        *(f"; {comment_text(h)}" for h in header),
        f"; firmware: {s.firmware}",
        *(f";   {comment_text(c)}" for c in FIRMWARE[s.firmware]["commands"]),
        f"; screw D {screw.diameter:.2f} mm, L/D {screw.ld_ratio:g}, metering depth {screw.metering_depth:.2f} mm, "
        f"flight width {screw.flight_width:.2f} mm, channel width {screw.channel_width():.2f} mm",
        f"; flow model: drag - pressure flow, shape factors F_d {f_d:.3f}, F_p {f_p:.3f}, against "
        f"{s.head_pressure / 1e6:.1f} MPa head pressure;",
        f"; Carreau melt mu0 {melt.mu0:g} Pa*s, mu_inf {melt.mu_inf:g} Pa*s, n {melt.n:g}, lambda {melt.lam:g} s, "
        f"density {melt.density:g} kg/m3",
        f"; handshake: each segment waits for input {s.enable_pin} ON ({wait(1)}), set by the robot's",
        "; extruder enable output, then runs its screw steps timed from that edge, and waits for it to go OFF.",
        f"; {len(segs)} deposit segments, bead {track_width:g} x {layer_height:g} mm, mode {s.mode}; the steps follow",
        f"; the robot's speed (motion model) through the screw's {s.response_s:g} s response (provisional): the bead",
        f"; stays within {100 * bead.worst:.1f} % of its section beyond {plan.edge_mm:g} mm of each start and stop "
        f"({100 * plan.bead_before.worst:.0f} % at one speed per segment)",
        f"; melt: {bead.volume_mm3 / 1000:.3f} cm3 leaves the nozzle; the primes push back what the suck-backs draw "
        f"({bead.drawn_mm3 / 1000:.3f} cm3 in all)",
        "; RUN THE ROBOT AT 100 % SPEED OVERRIDE: the steps are timed to its programmed motion (each segment",
        "; starts again in step at its enable edge); a slower robot gets its screw stopped before it stops.",
        "G21 ; mm",
        "M83 ; relative E" if s.mode == "volumetric" else "; spindle-style screw drive (M3/M5)",
    ]
    for zone, t in enumerate(s.zone_temps):
        lines.append(f"M104 S{t:.0f} T{zone} ; barrel zone {zone}")
    for zone, t in enumerate(s.zone_temps):
        lines.append(f"M109 S{t:.0f} T{zone} ; wait for zone {zone}")
    flows = np.concatenate([g.flows for g in plan.after]) if plan.after else np.zeros(0)
    rpm = rpm_of_flows(screw, np.abs(flows[flows != 0]), s, melt)
    rpm_at = np.zeros(len(flows))
    rpm_at[flows != 0] = rpm
    k = 0
    for g, steps, prof in zip(segs, plan.after, plan.motions):
        n = len(steps.flows)
        r = rpm_at[k : k + n]
        k += n
        ms = np.round(steps.times * 1000.0).astype(np.int64)
        lines.append(
            f"; segment {g.index}: points {g.start}..{g.stop - 1}, {g.length_mm:.2f} mm at {g.speed_mm_s:.2f} mm/s, "
            f"fills {g.section_mm2:.3f} mm2, {g.flow_mm3_s:.2f} mm3/s, {prof.total_s:.2f} s moving"
        )
        lines.append(f"{wait(1)} ; wait for the robot")
        t_end = steps.motion_s[1]
        for u, rr, t0, t1 in zip(steps.flows.tolist(), r.tolist(), ms[:-1].tolist(), ms[1:].tolist()):
            if t0 == int(round(t_end * 1000.0)):
                lines.append("M5" if s.mode == "spindle" else "; the robot stops")
                lines.append(f"{wait(0)} ; until the robot ends the segment")
            if s.mode == "spindle":
                back = "suck-back" if t0 >= int(round(t_end * 1000.0)) else "braking: the lead reverses the screw"
                lines.append(f"M3 S{rr:.3f}" if u > 0 else (f"M4 S{rr:.3f} ; {back}" if u < 0 else "M5"))
                lines.append(f"G4 P{t1 - t0}")
            elif u != 0:  # E over F takes the step's time; a negative E draws the melt back
                lines.append(f"G1 E{u * (t1 - t0) / 1000.0:.3f} F{abs(u) * 60.0:.3f}")
            else:
                lines.append(f"G4 P{t1 - t0}")
        if int(ms[-1]) == int(round(t_end * 1000.0)):  # no suck-back: the segment ends with the robot
            lines.append("M5" if s.mode == "spindle" else "; the robot stops")
            lines.append(f"{wait(0)} ; until the robot ends the segment")
        elif s.mode == "spindle":
            lines.append("M5")
    lines += ["M5", *(f"M104 S0 T{z}" for z in range(len(s.zone_temps))), "; end", ""]
    return "\n".join(lines)


def _levels(screw: Screw, s: MachiningSettings) -> list[tuple[str, float, float]]:
    """(label, depth cap mm, stock left on the flight faces mm) of each depth level: roughing
    steps of depth_per_pass down to finish_stock above the root, then finishing at full depth."""
    rough_to = screw.feed_depth - s.finish_stock
    caps = list(np.arange(s.depth_per_pass, rough_to - 1e-9, s.depth_per_pass)) + [rough_to]
    rough = [(f"roughing {k + 1}", float(c), s.finish_stock) for k, c in enumerate(caps)]
    return rough + [("finishing", float("inf"), 0.0)]


@dataclass(frozen=True)
class ChannelPass:
    """One helical pass of the cutter along the channel: flight turns t (K,), the cutter centre's
    axial position x (K,) mm and the depth it cuts to (K,) mm below the barrel radius."""

    label: str
    feed: float
    t: np.ndarray
    x: np.ndarray
    depth: np.ndarray


def channel_passes(screw: Screw, settings: MachiningSettings, per_turn: int) -> list[ChannelPass]:
    """The passes that cut the designed channel between the flight's turns (Paper V Table 2.1).

    At turn t the channel runs axially from the flight face at x_f(t) + e/2 to the next turn's
    face at x_f(t + 1) - e/2 (x_f the flight's centre, e its width). At each depth level the
    cutter steps across that width: the outer passes put the cut's edge on the flight faces
    (roughing leaves the finishing stock on them and on the root), the ones between are evenly spread
    at most `stepover` cut widths apart. The cut's axial half-width is the cutter radius over
    cos(helix angle at the cut's radius) in wrap mode (a radial end mill on the unrolled
    surface), the cutter radius in helical mode. InputError when the cutter does not fit.
    """
    s = settings
    R, rc, e = screw.diameter / 2.0, s.tool_diameter / 2.0, screw.flight_width
    turns = float(screw.turns_at(screw.length))
    if turns < 1.0:
        raise InputError(f"the screw has {turns:.2f} flight turns: no channel between two turns to machine")
    t = np.linspace(0.0, turns - 1.0, int(np.ceil((turns - 1.0) * per_turn)) + 1)
    # where a flight face changes its lead (a section boundary), sample the pass densely: the cutter
    # turns the corner there (below) and a straight move between far samples would cut into the flight
    bounds = screw.turns_at(screw.section_starts[1:3])  # the flight's turns at the section boundaries
    kinks = np.concatenate([bounds, bounds - 1.0])  # and the turns whose next turn is at one
    near = (kinks[:, None] + np.linspace(-0.1, 0.1, 41)[None, :]).ravel()
    t = np.unique(np.concatenate([t, near[(near > 0) & (near < turns - 1.0)]]))
    lo = _x_of_turns(screw, t) + e / 2.0
    hi = _x_of_turns(screw, t + 1.0) - e / 2.0
    centre = 0.5 * (lo + hi)
    fine = np.linspace(-1.0, turns + 1.0, int((turns + 2.0) * 1440) + 1)  # 0.25 deg
    lo_f = _x_of_turns(screw, np.clip(fine, 0.0, turns)) + e / 2.0
    hi_f = _x_of_turns(screw, np.clip(fine + 1.0, 0.0, turns)) - e / 2.0
    out = []
    for label, cap, stock in _levels(screw, s):
        r_tip = R - np.minimum(screw.depth_at(centre) - stock, cap)
        if s.mode == "wrap":
            # the cutter centre as close to each face as a disc of the cutter's radius on the unrolled
            # surface at the cut's radius allows: the face line eroded by the disc, sampled at 0.25 deg
            w = int(np.ceil(rc / (2.0 * np.pi * r_tip.min()) * 1440)) + 1
            k = np.searchsorted(fine, t)[:, None] + np.arange(-w, w + 1)[None, :]
            arc = 2.0 * np.pi * r_tip[:, None] * (fine[k] - t[:, None])
            reach = np.sqrt(np.maximum(rc**2 - arc**2, 0.0))
            inside = np.abs(arc) < rc
            first = np.where(inside, lo_f[k] + reach, -np.inf).max(axis=1) + stock
            last = np.where(inside, hi_f[k] - reach, np.inf).min(axis=1) - stock
        else:
            first, last = lo + rc + stock, hi - rc - stock
        span = last - first
        if span.min() < -1e-9:
            k = int(np.argmin(span))
            raise InputError(
                f"the screw's channel is {hi[k] - lo[k]:.2f} mm wide at x = {centre[k]:.1f} mm (pitch minus flight "
                f"width): narrower than the {s.tool_diameter:g} mm cutter's {hi[k] - lo[k] - span[k] - 2 * stock:.2f} "
                "mm cut"
                + (f" and {stock:g} mm finishing stock each side" if stock else "")
                + ": use a smaller [post] screw_tool_diameter_mm"
            )
        span = np.maximum(span, 0.0)
        n = int(np.ceil(span.max() / (s.stepover * s.tool_diameter) - 1e-9)) + 1 if span.max() > 1e-9 else 1
        feed = s.finish_feed if label == "finishing" else s.feed
        for j in range(n):
            x = first + (span * j / (n - 1) if n > 1 else 0.5 * span)
            depth = np.minimum(screw.depth_at(x) - stock, cap)  # roughing leaves the stock on the root too
            out.append(ChannelPass(f"{label}, pass {j + 1} of {n}", feed, t, x, depth))
    return out


def screw_machining_gcode(
    screw: Screw = Screw(), settings: MachiningSettings = MachiningSettings(), header: tuple[str, ...] = ()
) -> str:
    """G-code cutting the progressive screw's channel (varying pitch and root depth), see channel_passes.

    Coordinates: X along the screw axis from the feed end (wrap mode) or Z (helical mode);
    wrap: A the rotation (deg), Z the cutter tip's distance from the screw axis.
    """
    s = settings
    R = screw.diameter / 2.0
    passes = channel_passes(screw, s, int(np.ceil(360.0 / s.step_deg)) if s.mode == "wrap" else 4)
    lines = [
        "; robohm: progressive screw channel (Paper V Table 2.1 does the same on the shop's 5-axis CNC)",
        *(f"; {comment_text(h)}" for h in header),
        "; units: mm, mm/min, deg",
        f"; D {screw.diameter:.3f} mm, L {screw.length:.3f} mm, "
        f"sections {', '.join(f'{v:.2f}' for v in screw.section_lengths)} mm,",
        f"; pitches {', '.join(f'{p:.3f}' for p in screw.pitch)} mm, flight width {screw.flight_width:.3f} mm, "
        f"channel widths {', '.join(f'{p - screw.flight_width:.3f}' for p in screw.pitch)} mm (axial),",
        f"; depth {screw.feed_depth:.3f} -> {screw.metering_depth:.3f} mm",
        f"; mode {s.mode}, tool T{s.tool} D{s.tool_diameter:g}, {len(passes)} passes "
        f"({len(_levels(screw, s))} depth levels, stepping across the channel), stepover {s.stepover:g}",
        "G21 G90 G17",
        f"M6 T{s.tool}",
        f"S{s.spindle_rpm:.0f} M3",
    ]
    if s.mode == "wrap":
        lines.append("; wrap: X axial (mm), A rotation (deg), Z cutter tip radius (mm)")
        lines.append(f"G0 Z{R + s.safe_clearance:.3f}")
        for p in passes:
            a = 360.0 * p.t
            z = R - p.depth
            lines.append(f"; {p.label}")
            lines.append(f"G0 X{p.x[0]:.3f} A{a[0]:.3f}")
            lines.append(f"G1 Z{z[0]:.3f} F{p.feed:.1f}")
            moves = np.column_stack([p.x[1:], a[1:], z[1:]])
            if s.inverse_time:
                # G93: F is 1/minutes for each move; the helix's length at the cut radius over the feed
                seg = np.hypot(np.diff(p.x), np.pi * 2.0 * np.minimum(z[1:], z[:-1]) * np.diff(a) / 360.0)
                inv = p.feed / np.maximum(seg, 1e-9)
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
        lines.append("; helical: Z along the screw axis; the cutter centre follows the channel in quarter-turn G2 arcs")
        rt = s.tool_diameter / 2.0
        out_r = R + rt + s.safe_clearance
        for p in passes:
            lines.append(f"; {p.label}")
            theta = 2.0 * np.pi * p.t
            lines.append(f"G0 X{_f(out_r * np.cos(theta[0]))} Y{_f(-out_r * np.sin(theta[0]))} Z{_f(p.x[0])}")
            r_now = None
            for k in range(len(p.t) - 1):
                r = R - 0.5 * (p.depth[k] + p.depth[k + 1]) + rt
                if r_now is None or abs(r - r_now) > 1e-9:  # radial step at the current angle
                    lines.append(f"G1 X{_f(r * np.cos(theta[k]))} Y{_f(-r * np.sin(theta[k]))} F{p.feed:.1f}")
                    r_now = r
                lines.append(
                    f"G2 X{_f(r * np.cos(theta[k + 1]))} Y{_f(-r * np.sin(theta[k + 1]))} Z{_f(p.x[k + 1])} "
                    f"I{_f(-r * np.cos(theta[k]))} J{_f(r * np.sin(theta[k]))} F{p.feed:.1f}"
                )
            lines.append(f"G1 X{_f(out_r * np.cos(theta[-1]))} Y{_f(-out_r * np.sin(theta[-1]))} ; out of the channel")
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
    path: Toolpath,
    spindle_rpm: float = 8000.0,
    tool: int = 1,
    feed_scale: float = 60.0,
    clearance: float = 5.0,
    header: tuple[str, ...] = (),
    frame: str = "the path's frame",
) -> str:
    """3-axis CNC G-code of the path's machining segments only (MACHINE moves as G1 with F =
    speed x 60 mm/min), points in the path's frame (mm): each segment entered by a rapid at a safe
    height (clearance above the highest machining point) and a plunge onto its start, left by a
    rapid up. A segment whose tool axis is not along +z cannot be cut on 3 axes: it is left out
    and named in the header (the robot's own program machines it). InputError when the path has
    no machining to write."""
    # a segment's moves end at points a..b-1 and start from a-1 (at the path's start, from point 0)
    runs = [(max(a, 1), b) for k, a, b in path.segments() if k == MACHINE and b > max(a, 1)]
    if not runs:
        raise InputError("machining G-code: the path has no machining segment")
    axis = np.asarray(path.axis, dtype=float)
    vertical = [bool(np.all(axis[a - 1 : b, 2] > np.cos(np.radians(0.5)))) for a, b in runs]
    kept = [r for r, v in zip(runs, vertical) if v]
    skipped = [i for i, v in enumerate(vertical) if not v]
    lines = ["; robohm machining program: the job's machining segments for a 3-axis CNC"]
    lines += [f"; {comment_text(h)}" for h in header]
    lines.append(f"; coordinates: {comment_text(frame)}; units mm, mm/min; tool T{tool}, spindle {spindle_rpm:.0f} rpm")
    lines.append(f"; {len(kept)} of {len(runs)} machining segments")
    if skipped:
        lines.append(
            f"; left out (tool axis not along +z, machined by the robot program): segments {comment_text(str(skipped))}"
        )
    if not kept:
        raise InputError(
            "machining G-code: every machining segment has a tilted tool axis; a 3-axis CNC cannot cut them "
            "(the robot program machines them)"
        )
    lines += ["G21 G90 G17", f"M6 T{tool}", f"S{spindle_rpm:.0f} M3"]
    top = max(float(path.points[a - 1 : b, 2].max()) for a, b in kept)
    safe = top + clearance
    lines.append(f"G0 Z{_f(safe, 3)}")
    for a, b in kept:
        p = np.round(path.points[a - 1 : b], 4) + 0.0
        feed = path.speed[a:b] * feed_scale
        lines.append(f"G0 X{_f(p[0, 0])} Y{_f(p[0, 1])}")
        lines.append(f"G1 Z{_f(p[0, 2])} F{feed[0]:.1f} ; plunge")
        lines.extend("G1 X%.4f Y%.4f Z%.4f F%.1f" % (*xyz, f) for xyz, f in zip(p[1:].tolist(), feed.tolist()))
        lines.append(f"G0 Z{_f(safe, 3)}")
    lines += ["M5", "M30", ""]
    return "\n".join(lines)
