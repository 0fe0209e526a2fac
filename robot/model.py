"""Robot models: standard DH rows, joint limits, tool, base and joint stiffness, from TOML.

Units: mm for lengths, degrees for angles, N*m/rad for joint stiffness. The controller joint
convention is ``theta_dh = sign * q + theta_offset`` with q the controller (pendant) angle.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

import numpy as np

from robot.exceptions import InputError
from robot.poses import pose_matrix

ROBOTS_DIR = Path(__file__).parent / "robots"

# section -> key -> (required, length) ; length None means scalar string, 0 a number
_SCHEMA: dict[str, dict[str, tuple[bool, int | None]]] = {
    "": {"name": (True, None), "program_prefix": (False, None)},
    "dh": {"d": (True, 6), "a": (True, 6), "alpha": (True, 6), "theta_offset": (False, 6)},
    "joints": {
        "sign": (False, 6),
        "lower": (True, 6),
        "upper": (True, 6),
        "stiffness": (False, 6),
        "max_speed": (False, 6),
    },
    "tool": {"xyz": (False, 3), "rzyx": (False, 3)},
    "base": {"xyz": (False, 3), "rzyx": (False, 3)},
    "links": {"radius": (False, 6)},
    "motion": {
        "tcp_accel": (False, 0),
        "tcp_jerk": (False, 0),
        "joint_accel": (False, 6),
        "accuracy_mm": (False, 8),
        "accel_levels": (False, 4),
    },
}

#: Order-of-magnitude placeholder joint stiffness for a heavy-payload arm, N*m/rad.
DEFAULT_STIFFNESS = (2.0e6, 2.0e6, 1.5e6, 0.5e6, 0.5e6, 0.3e6)
#: Placeholder joint speed limits of a 300 kg class arm, deg/s (used when a model gives none).
DEFAULT_MAX_SPEED = (85.0, 80.0, 80.0, 110.0, 110.0, 170.0)
#: Placeholder motion limits of a 300 kg class arm carrying a heavy tool (robot.trajectory): TCP
#: acceleration mm/s^2 and jerk mm/s^3 (a/j = 0.2 s to build the acceleration up), joint accelerations
#: deg/s^2, the zone of each accuracy level A=1..8 (mm) and the acceleration factor of AC=0..3.
DEFAULT_TCP_ACCEL = 1000.0
DEFAULT_TCP_JERK = 5000.0
DEFAULT_JOINT_ACCEL = (120.0, 120.0, 120.0, 200.0, 200.0, 300.0)
DEFAULT_ACCURACY_MM = (0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 25.0, 50.0)
DEFAULT_ACCEL_LEVELS = (1.0, 0.75, 0.5, 0.25)


@dataclass(frozen=True)
class RobotModel:
    """A 6R serial arm described by standard DH rows.

    ``dh`` is (6,4) with columns d (mm), a (mm), alpha (deg), theta_offset (deg), and
    A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). ``joint_limits`` (6,2) are controller
    degrees. ``tool`` maps flange -> TCP and ``base`` world -> robot base (4x4, mm).
    """

    name: str
    dh: np.ndarray
    joint_limits: np.ndarray
    joint_sign: np.ndarray = field(default_factory=lambda: np.ones(6))
    joint_stiffness: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_STIFFNESS))
    joint_max_speed: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_MAX_SPEED))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    program_prefix: str = "ROBOT-01"
    source: str = "<memory>"
    #: collision capsules: link i runs from DH origin i-1 to origin i with this radius (mm); None: not modelled
    link_radius: np.ndarray | None = None
    #: the motion model's limits (robot.trajectory): TCP acceleration mm/s^2 and jerk mm/s^3, joint
    #: accelerations (6,) deg/s^2, zones of A=1..8 (mm), acceleration factors of AC=0..3
    tcp_accel: float = DEFAULT_TCP_ACCEL
    tcp_jerk: float = DEFAULT_TCP_JERK
    joint_accel: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_JOINT_ACCEL))
    accuracy_mm: tuple[float, ...] = DEFAULT_ACCURACY_MM
    accel_levels: tuple[float, ...] = DEFAULT_ACCEL_LEVELS

    @cached_property
    def dh_rad(self) -> np.ndarray:
        """DH rows with alpha and theta_offset in radians (6,4)."""
        out = np.array(self.dh, dtype=float)
        out[:, 2:] = np.radians(out[:, 2:])
        return out

    def to_dh(self, q_deg: np.ndarray) -> np.ndarray:
        """DH joint angles in radians from controller angles in degrees (any leading shape)."""
        return self.joint_sign * np.radians(q_deg) + self.dh_rad[:, 3]

    def from_dh(self, theta_rad: np.ndarray) -> np.ndarray:
        """Controller angles in degrees from DH joint angles in radians (not wrapped)."""
        return np.degrees((theta_rad - self.dh_rad[:, 3]) * self.joint_sign)

    def derived(self, key: str, build: Callable[["RobotModel"], Any]) -> Any:
        """build(self), computed once per model and kept with it (IK constants, weights, ...)."""
        cache = self.__dict__.setdefault("_derived", {})
        if key not in cache:
            cache[key] = build(self)
        return cache[key]

    def with_tool(self, tool: np.ndarray) -> "RobotModel":
        """A copy with another flange -> TCP transform (4x4, mm)."""
        return replace(self, tool=np.asarray(tool, dtype=float))

    def with_base(self, base: np.ndarray) -> "RobotModel":
        """A copy with another world -> base transform (4x4, mm)."""
        return replace(self, base=np.asarray(base, dtype=float))


def robot_from_dh(
    name: str,
    d: list[float],
    a: list[float],
    alpha: list[float],
    theta_offset: list[float] | None = None,
    lower: list[float] | None = None,
    upper: list[float] | None = None,
    sign: list[float] | None = None,
    tool_xyz: list[float] | None = None,
) -> RobotModel:
    """Build a RobotModel from DH rows (mm, deg); limits default to +-180 deg."""
    dh = np.column_stack([d, a, alpha, theta_offset if theta_offset is not None else np.zeros(6)]).astype(float)
    limits = np.column_stack(
        [lower if lower is not None else [-180.0] * 6, upper if upper is not None else [180.0] * 6]
    )
    tool = np.eye(4)
    if tool_xyz is not None:
        tool[:3, 3] = tool_xyz
    model = RobotModel(
        name=name,
        dh=dh,
        joint_limits=limits.astype(float),
        joint_sign=np.asarray(sign if sign is not None else np.ones(6), dtype=float),
        tool=tool,
    )
    _check_model(model, "<memory>")
    return model


def builtin_robots() -> list[str]:
    """Names of the robot models shipped with robohm."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def load_robot(path_or_name: str | Path) -> RobotModel:
    """Load a robot model from a TOML file, or a built-in model by name.

    Raises InputError naming the file and key for anything missing or malformed.
    """
    text = str(path_or_name)
    builtin = ROBOTS_DIR / f"{text}.toml"
    if "/" not in text and not text.endswith(".toml") and builtin.is_file():
        path = builtin
    else:
        path = Path(text)
        if not path.is_file():
            raise InputError(
                f"unknown robot '{text}': expected a built-in name ({', '.join(builtin_robots())}) "
                "or the path of a robot TOML file"
            )
    try:
        raw = path.read_bytes()
        if len(raw) > 1_000_000:
            raise InputError(f"{path}: robot file larger than 1 MB")
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{path}: nested too deeply to be a robot file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    return robot_from_mapping(data, str(path))


def _vector(data: dict, section: str, key: str, length: int, where: str) -> np.ndarray:
    value = data[key]
    label = f"{section}.{key}" if section else key
    if not isinstance(value, list) or len(value) != length:
        raise InputError(f"{where}: {label} must be a list of {length} numbers, got {value!r}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise InputError(f"{where}: {label} must hold only numbers, got {value!r}")
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: {label} must be finite numbers, got {value!r}")
    return arr


def robot_from_mapping(data: dict, where: str = "<memory>") -> RobotModel:
    """Build and validate a RobotModel from a parsed TOML mapping (see robot/robots/*.toml)."""
    for key in data:
        if key not in _SCHEMA and key not in _SCHEMA[""]:
            raise InputError(
                f"{where}: unknown key '{key}' (expected one of: "
                f"{', '.join(k for k in list(_SCHEMA['']) + list(_SCHEMA) if k)})"
            )
    values: dict[str, dict] = {}
    for section, keys in _SCHEMA.items():
        table = data if section == "" else data.get(section, {})
        if not isinstance(table, dict):
            raise InputError(f"{where}: '{section}' must be a table [{section}]")
        if section:
            for key in table:
                if key not in keys:
                    raise InputError(f"{where}: unknown key '{section}.{key}' (expected one of: {', '.join(keys)})")
        values[section] = {}
        for key, (required, length) in keys.items():
            label = f"{section}.{key}" if section else key
            if key not in table:
                if required:
                    raise InputError(f"{where}: missing key '{label}'")
                continue
            if length is None:
                if not isinstance(table[key], str) or not table[key].strip():
                    raise InputError(f"{where}: {label} must be a non-empty string, got {table[key]!r}")
                values[section][key] = table[key]
            elif length == 0:
                v = table[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                    raise InputError(f"{where}: {label} must be a positive number, got {v!r}")
                values[section][key] = float(v)
            else:
                values[section][key] = _vector(table, section, key, length, where)

    dh = values["dh"]
    joints = values["joints"]
    sign = joints.get("sign", np.ones(6))
    if not np.all(np.isin(sign, (-1.0, 1.0))):
        raise InputError(f"{where}: joints.sign must hold only 1 or -1, got {sign.tolist()}")
    stiffness = joints.get("stiffness", np.array(DEFAULT_STIFFNESS))
    if np.any(stiffness <= 0):
        raise InputError(f"{where}: joints.stiffness must be positive (N*m/rad), got {stiffness.tolist()}")
    max_speed = joints.get("max_speed", np.array(DEFAULT_MAX_SPEED))
    if np.any(max_speed <= 0):
        raise InputError(f"{where}: joints.max_speed must be positive (deg/s), got {max_speed.tolist()}")

    def transform(section: str) -> np.ndarray:
        t = values[section]
        return pose_matrix(np.concatenate([t.get("xyz", np.zeros(3)), t.get("rzyx", np.zeros(3))]))[0]

    model = RobotModel(
        name=values[""]["name"],
        program_prefix=values[""].get("program_prefix", "ROBOT-01"),
        dh=np.column_stack([dh["d"], dh["a"], dh["alpha"], dh.get("theta_offset", np.zeros(6))]),
        joint_limits=np.column_stack([joints["lower"], joints["upper"]]),
        joint_sign=sign,
        joint_stiffness=stiffness,
        joint_max_speed=max_speed,
        tool=transform("tool"),
        base=transform("base"),
        source=where,
        link_radius=values["links"].get("radius"),
        **_motion(values["motion"], where),
    )
    if model.link_radius is not None and np.any(model.link_radius < 0):
        raise InputError(f"{where}: links.radius must be >= 0 mm, got {model.link_radius.tolist()}")
    _check_model(model, where)
    return model


def _motion(table: dict, where: str) -> dict:
    """The [motion] keys as RobotModel fields, checked: positive limits, increasing zones, factors in (0, 1]."""
    out: dict[str, Any] = {}
    if "tcp_accel" in table:
        out["tcp_accel"] = table["tcp_accel"]
    if "tcp_jerk" in table:
        out["tcp_jerk"] = table["tcp_jerk"]
    if "joint_accel" in table:
        if np.any(table["joint_accel"] <= 0):
            raise InputError(
                f"{where}: motion.joint_accel must be positive (deg/s^2), got {table['joint_accel'].tolist()}"
            )
        out["joint_accel"] = table["joint_accel"]
    if "accuracy_mm" in table:
        zones = table["accuracy_mm"]
        if np.any(zones <= 0) or np.any(np.diff(zones) <= 0):
            raise InputError(
                f"{where}: motion.accuracy_mm must be 8 increasing zone sizes above 0 mm (A=1..8), got {zones.tolist()}"
            )
        out["accuracy_mm"] = tuple(float(z) for z in zones)
    if "accel_levels" in table:
        f = table["accel_levels"]
        if np.any(f <= 0) or np.any(f > 1):
            raise InputError(f"{where}: motion.accel_levels must be factors in (0, 1] (AC=0..3), got {f.tolist()}")
        out["accel_levels"] = tuple(float(x) for x in f)
    return out


#: NACHI program file names: <prefix>-A.<NNN>; the prefix is the controller's robot name.
PROGRAM_PREFIX = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,23}")


def _check_model(model: RobotModel, where: str) -> None:
    if not PROGRAM_PREFIX.fullmatch(model.program_prefix):
        raise InputError(
            f"{where}: program_prefix = {model.program_prefix!r}: expected 1 to 24 letters, digits, "
            "'-' or '_' (the controller's robot name, e.g. SC300F-01), starting with a letter or digit"
        )
    lo, hi = model.joint_limits.T
    for j in range(6):
        if lo[j] >= hi[j]:
            raise InputError(
                f"{where}: joints.lower[{j}] = {lo[j]:g} must be below joints.upper[{j}] = {hi[j]:g} (J{j + 1})"
            )
        if hi[j] - lo[j] > 720:
            raise InputError(f"{where}: J{j + 1} range {lo[j]:g}..{hi[j]:g} deg spans more than 720 deg")
