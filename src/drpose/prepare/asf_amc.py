"""Acclaim ASF (skeleton) and AMC (motion) files, as in the CMU mocap database, and their kinematics.

ASF: ``:units`` (``length L``: one file unit is 1/L inch; ``angle deg|rad``), ``:root`` (``order`` of the
AMC root values, ``axis`` order of ``orientation``, ``position``), ``:bonedata`` (per bone: ``direction``
in the world frame at rest, ``length``, ``axis`` angles + order, ``dof``, ``limits``) and ``:hierarchy``.
AMC: frames, each a frame number and one line ``<bone> <values...>`` per bone with dof, in dof order.

Forward kinematics, the ASF way (the root is a point; every bone starts where its parent ends):

- ``C`` = rotation from the bone's ``axis`` angles in their order, fixed axes (``XYZ``: X first, so
  ``C = Rz @ Ry @ Rx``); ``M`` = rotation from the frame's dof values in ``dof`` order, same rule;
- local rotation ``L = C @ M @ C^-1``; global ``G = G_parent @ L``;
- ``end = start + G @ (direction * length)``.
The root: ``L = C_root @ M_root @ C_root^-1`` (C from ``orientation`` in ``axis`` order, M from the
root's rotation values in ``order``), position = ``position`` + the translation values.
Points: ``root``, ``<bone>`` (the bone's start) and ``<bone>_end``, in file length units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drpose.errors import UserError

INCH_MM = 25.4
ROTATION_DOF = ("rx", "ry", "rz")
ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")


class AsfAmcError(UserError):
    """An ASF or AMC file that does not follow the format; the message names the file and line."""


@dataclass(frozen=True)
class AsfBone:
    """One ``:bonedata`` entry."""

    name: str
    direction: np.ndarray  # (3,) unit vector, world frame at rest
    length: float  # file units
    axis: np.ndarray  # (3,) angles, in the file's angle unit
    axis_order: str  # e.g. "XYZ"
    dof: tuple[str, ...]  # subset of rx ry rz, in AMC value order
    limits: tuple[tuple[float, float], ...]
    parent: str = ""


@dataclass
class AsfSkeleton:
    """A parsed ASF file; ``bones`` is ordered so that every parent comes before its children."""

    path: Path
    length_unit: float  # ``:units length``: one file unit = 1 / length_unit inch
    angle_unit: str  # "deg" or "rad"
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray  # (3,)
    root_orientation: np.ndarray  # (3,)
    bones: list[AsfBone] = field(default_factory=list)

    @property
    def mm_per_unit(self) -> float:
        return INCH_MM / self.length_unit

    @property
    def point_names(self) -> list[str]:
        return ["root"] + [b.name for b in self.bones] + [f"{b.name}_end" for b in self.bones]


def _euler(angles: np.ndarray, axes: str, degrees: bool) -> np.ndarray:
    """Fixed-axis rotations applied in the order of ``axes`` (lower case = extrinsic): (..., k) -> (..., 3, 3)."""
    flat = np.asarray(angles, dtype=np.float64).reshape(-1, len(axes))
    return Rotation.from_euler(axes.lower(), flat, degrees=degrees).as_matrix().reshape(
        np.shape(angles)[:-1] + (3, 3))


class _Lines:
    """Non-comment lines of a file with their numbers."""

    def __init__(self, path: Path) -> None:
        self.path = path
        raw = path.read_text(errors="replace").splitlines()
        self.items = [(n + 1, line.strip()) for n, line in enumerate(raw)
                      if line.strip() and not line.lstrip().startswith("#")]
        self.pos = 0

    def error(self, line: int, message: str) -> AsfAmcError:
        return AsfAmcError(f"{self.path}, line {line}: {message}")

    def numbers(self, line: int, tokens: list[str], count: int, what: str, allow_inf: bool = False) -> np.ndarray:
        expected = f"{count} number{'s' if count > 1 else ''}"
        if len(tokens) != count:
            raise self.error(line, f"{what}: expected {expected}, found {len(tokens)} values")
        try:
            values = np.array([float(t) for t in tokens])
        except ValueError:
            raise self.error(line, f"{what}: expected {expected}, found '{' '.join(tokens)}'") from None
        if np.isnan(values).any() or (not allow_inf and np.isinf(values).any()):
            raise self.error(line, f"{what}: expected {'' if allow_inf else 'finite '}numbers, found non-finite "
                                   f"'{' '.join(tokens)}'")
        return values


def _parse_bone(lines: _Lines, begin_line: int) -> AsfBone:
    fields: dict[str, object] = {"dof": (), "limits": ()}
    while lines.pos < len(lines.items):
        number, text = lines.items[lines.pos]
        lines.pos += 1
        key, *rest = text.split()
        if key == "end":
            missing = [k for k in ("name", "direction", "length", "axis") if k not in fields]
            if missing:
                raise lines.error(number, f"bone block from line {begin_line} lacks {', '.join(missing)}")
            if len(fields["limits"]) not in (0, len(fields["dof"])):
                raise lines.error(number, f"bone '{fields['name']}': {len(fields['limits'])} limits for "
                                          f"{len(fields['dof'])} dof")
            return AsfBone(**fields)
        if key == "name":
            if len(rest) != 1:
                raise lines.error(number, f"name: expected one bone name, found '{text}'")
            fields["name"] = rest[0]
        elif key == "direction":
            fields["direction"] = lines.numbers(number, rest, 3, "direction")
        elif key == "length":
            fields["length"] = float(lines.numbers(number, rest, 1, "length")[0])
            if fields["length"] < 0:
                raise lines.error(number, f"length: expected a non-negative number, found '{rest[0]}'")
        elif key == "axis":
            if len(rest) != 4 or sorted(rest[3].upper()) != ["X", "Y", "Z"]:
                raise lines.error(number, f"axis: expected 3 angles and an order such as XYZ, found '{text}'")
            fields["axis"] = lines.numbers(number, rest[:3], 3, "axis")
            fields["axis_order"] = rest[3].upper()
        elif key == "dof":
            bad = [d for d in rest if d not in ROTATION_DOF]
            if bad:
                raise lines.error(number, f"dof {bad} not supported for bones (only rx ry rz)")
            fields["dof"] = tuple(rest)
        elif key == "limits":
            limits, remaining = [], text[len("limits"):]
            while True:
                pair = remaining.replace("(", " ").replace(")", " ").split()
                limits.append(tuple(lines.numbers(number, pair, 2, "limits", allow_inf=True)))
                if len(limits) == len(fields["dof"]) or lines.pos >= len(lines.items):
                    break
                number, remaining = lines.items[lines.pos]
                if not remaining.startswith("("):
                    break
                lines.pos += 1
            fields["limits"] = tuple(limits)
        elif key not in ("id", "bodymass", "cofmass"):
            raise lines.error(number, f"unknown bone field '{key}'")
    raise lines.error(lines.items[-1][0], f"end of file inside the bone block from line {begin_line} "
                                          "(expected 'end')")


def read_asf(path: str | Path) -> AsfSkeleton:
    """Parse an ASF skeleton; raises :class:`AsfAmcError` (file, line, what was expected)."""
    lines = _Lines(Path(path))
    skel = AsfSkeleton(lines.path, 1.0, "deg", ROOT_CHANNELS, "XYZ", np.zeros(3), np.zeros(3))
    bones: dict[str, AsfBone] = {}
    children: dict[str, list[str]] = {}
    section = ""
    while lines.pos < len(lines.items):
        number, text = lines.items[lines.pos]
        lines.pos += 1
        key, *rest = text.split()
        if key.startswith(":"):
            section = key
            continue
        if section == ":units":
            if key == "length":
                skel.length_unit = float(lines.numbers(number, rest, 1, "units length")[0])
                if not skel.length_unit > 0:
                    raise lines.error(number, f"units length: expected a positive number, found '{rest[0]}'")
            elif key == "angle":
                if rest not in (["deg"], ["rad"]):
                    raise lines.error(number, f"angle unit: expected 'deg' or 'rad', found '{' '.join(rest)}'")
                skel.angle_unit = rest[0]
            elif key != "mass":
                raise lines.error(number, f"unknown :units entry '{key}' (expected mass, length, angle)")
        elif section == ":root":
            if key == "order":
                if sorted(t.upper() for t in rest) != sorted(ROOT_CHANNELS):
                    raise lines.error(number, f"root order: expected a permutation of {ROOT_CHANNELS}")
                skel.root_order = tuple(t.upper() for t in rest)
            elif key == "axis":
                skel.root_axis = rest[0].upper() if rest else ""
                if sorted(skel.root_axis) != ["X", "Y", "Z"]:
                    raise lines.error(number, f"root axis: expected an order such as XYZ, found '{text}'")
            elif key == "position":
                skel.root_position = lines.numbers(number, rest, 3, "root position")
            elif key == "orientation":
                skel.root_orientation = lines.numbers(number, rest, 3, "root orientation")
            else:
                raise lines.error(number, f"unknown :root entry '{key}' (expected order, axis, position, "
                                          "orientation)")
        elif section == ":bonedata" and key == "begin":
            bone = _parse_bone(lines, number)
            if bone.name in bones or bone.name == "root":
                raise lines.error(number, f"bone name '{bone.name}' used twice")
            bones[bone.name] = bone
        elif section == ":hierarchy" and key not in ("begin", "end"):
            for name in [key] + rest:
                if name != "root" and name not in bones:
                    raise lines.error(number, f"hierarchy names '{name}', which is not a bone in :bonedata")
            children.setdefault(key, []).extend(rest)
    ordered, queue, seen = [], ["root"], {"root"}
    while queue:  # breadth-first from the root: parents before children
        parent = queue.pop(0)
        for child in children.get(parent, []):
            if child in seen:
                raise AsfAmcError(f"{lines.path}: bone '{child}' has more than one parent in :hierarchy")
            seen.add(child)
            queue.append(child)
            b = bones[child]
            ordered.append(AsfBone(b.name, b.direction, b.length, b.axis, b.axis_order, b.dof, b.limits, parent))
    unplaced = sorted(set(bones) - seen)
    if not bones or unplaced:
        raise AsfAmcError(f"{lines.path}: bones not reachable from 'root' in :hierarchy: {unplaced or 'none defined'}")
    skel.bones = ordered
    return skel


@dataclass
class AmcMotion:
    """AMC frames on an ASF skeleton: per-bone dof values and the kinematics that turn them into points."""

    skeleton: AsfSkeleton
    values: dict[str, np.ndarray]  # bone -> (F, len(dof)); "root" -> (F, 6) in root order
    degrees: bool
    path: Path

    @property
    def point_names(self) -> list[str]:
        return self.skeleton.point_names

    def __len__(self) -> int:
        return len(self.values["root"])

    def local_rotations(self) -> np.ndarray:
        """``C @ M @ C^-1`` per node (root, then bones): (F, 1 + bones, 3, 3)."""
        skel, deg_file = self.skeleton, self.skeleton.angle_unit == "deg"
        out = np.empty((len(self), 1 + len(skel.bones), 3, 3))
        rot_idx = [i for i, c in enumerate(skel.root_order) if c.startswith("R")]
        c_root = _euler(skel.root_orientation, skel.root_axis, deg_file)
        m_root = _euler(self.values["root"][:, rot_idx], "".join(skel.root_order[i][1] for i in rot_idx),
                        self.degrees)  # (F, 3, 3)
        out[:, 0] = c_root @ m_root @ c_root.T
        for j, bone in enumerate(skel.bones, start=1):
            c = _euler(bone.axis, bone.axis_order, deg_file)  # (3, 3)
            if bone.dof:
                m = _euler(self.values[bone.name], "".join(d[1] for d in bone.dof), self.degrees)
                out[:, j] = c @ m @ c.T  # local rotation C M C^-1 (C orthonormal: C^-1 = C^T)
            else:
                out[:, j] = np.eye(3)
        return out

    def local_translations(self) -> np.ndarray:
        """Root translation from the AMC values, zeros for bones: (F, 1 + bones, 3)."""
        out = np.zeros((len(self), 1 + len(self.skeleton.bones), 3))
        order = self.skeleton.root_order
        for axis, channel in enumerate(("TX", "TY", "TZ")):
            out[:, 0, axis] = self.values["root"][:, order.index(channel)]
        return out

    def positions(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
        """Points (F, 1 + 2 * bones, 3) in file units, in :attr:`point_names` order."""
        skel = self.skeleton
        frames, n = rotations.shape[0], len(skel.bones)
        index = {b.name: j for j, b in enumerate(skel.bones, start=1)}
        index["root"] = 0
        glob = np.empty((frames, 1 + n, 3, 3))
        ends = np.empty((frames, 1 + n, 3))
        starts = np.empty((frames, 1 + n, 3))
        glob[:, 0] = rotations[:, 0]
        starts[:, 0] = ends[:, 0] = skel.root_position + translations[:, 0]
        for j, bone in enumerate(skel.bones, start=1):
            p = index[bone.parent]
            glob[:, j] = glob[:, p] @ rotations[:, j]
            starts[:, j] = ends[:, p]
            ends[:, j] = starts[:, j] + glob[:, j] @ (bone.direction * bone.length)  # (F, 3)
        return np.concatenate([starts, ends[:, 1:]], axis=1)


def read_amc(path: str | Path, skeleton: AsfSkeleton) -> AmcMotion:
    """Parse an AMC file for ``skeleton``; raises :class:`AsfAmcError` (file, line, what was expected)."""
    path = Path(path)
    widths = {b.name: len(b.dof) for b in skeleton.bones if b.dof}
    widths["root"] = len(skeleton.root_order)
    degrees = skeleton.angle_unit == "deg"
    rows: dict[str, list[list[str]]] = {name: [] for name in widths}
    frame, frame_line, seen = 0, 0, set(widths)
    lines = path.read_text(errors="replace").splitlines()

    def close_frame(at_line: int) -> None:
        missing = [name for name in widths if name not in seen]
        if missing:
            raise AsfAmcError(f"{path}, line {at_line}: frame {frame} (from line {frame_line}) has no values "
                              f"for {missing}; expected one line per bone with dof (file truncated?)")

    for number, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text or text.startswith("#"):
            continue
        if text.startswith(":"):
            if frame:
                raise AsfAmcError(f"{path}, line {number}: header keyword '{text}' after the first frame")
            if text.upper() in (":DEGREES", ":RADIANS"):
                degrees = text.upper() == ":DEGREES"
            continue
        tokens = text.split()
        if len(tokens) == 1 and tokens[0].isascii() and tokens[0].isdigit():
            close_frame(number)
            if int(tokens[0]) != frame + 1:
                raise AsfAmcError(f"{path}, line {number}: expected frame number {frame + 1}, found {tokens[0]}")
            frame, frame_line, seen = frame + 1, number, set()
            continue
        name, values = tokens[0], tokens[1:]
        if frame == 0:
            raise AsfAmcError(f"{path}, line {number}: expected a frame number before '{name}'")
        if name not in widths:
            raise AsfAmcError(f"{path}, line {number}: '{name}' is not a bone with dof in {skeleton.path.name}")
        if name in seen:
            raise AsfAmcError(f"{path}, line {number}: bone '{name}' appears twice in frame {frame}")
        if len(values) != widths[name]:
            raise AsfAmcError(f"{path}, line {number}: bone '{name}' expects {widths[name]} values, found "
                              f"{len(values)}")
        for tok in values:
            try:
                value = float(tok)
            except ValueError:
                raise AsfAmcError(f"{path}, line {number}: bone '{name}': value '{tok}' is not a number") from None
            if not np.isfinite(value):
                raise AsfAmcError(f"{path}, line {number}: bone '{name}': value '{tok}' is not a finite number")
        seen.add(name)
        rows[name].append(values)
    if frame == 0:
        raise AsfAmcError(f"{path}, line {len(lines)}: no frames (expected a frame number, then bone lines)")
    close_frame(len(lines))
    return AmcMotion(skeleton, {name: np.array(v, dtype=np.float64) for name, v in rows.items()}, degrees, path)
