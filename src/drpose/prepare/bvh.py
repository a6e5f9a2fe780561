"""BVH motion files: parser (HIERARCHY + MOTION) and forward kinematics vectorised over frames.

Conventions (the common reading of the format, e.g. Biovision's and CMU/cgspeed's files):

- A joint's rotation channels compose in the order listed, intrinsically: ``Zrotation Yrotation
  Xrotation`` gives ``R = Rz(a1) @ Ry(a2) @ Rx(a3)`` acting on column vectors; any order of the three
  axes (and repeated axes such as ``Z X Z``) is allowed. Angles are in degrees.
- A joint's local translation is its ``OFFSET`` plus its position channels (usually only the root has
  them); rotation channels do not move the joint itself, only its children.
- ``End Site`` points are named ``<joint>_end`` after the joint that holds them.

Forward kinematics: ``G_j = G_parent @ R_j`` and ``p_j = p_parent + G_parent @ (offset_j + t_j)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drpose.errors import UserError

POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
ROTATION_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}


class BvhError(UserError):
    """A BVH file that does not follow the format; the message names the file and line."""


@dataclass(frozen=True)
class BvhNode:
    """A joint (with channels, possibly none) or an end site (``channels == ()``, ``end_site``)."""

    name: str
    parent: int  # index into BvhMotion.nodes, -1 for the root
    offset: np.ndarray  # (3,)
    channels: tuple[str, ...]
    end_site: bool = False


@dataclass
class BvhMotion:
    """A parsed BVH file: the node tree and the channel values of every frame."""

    nodes: list[BvhNode]
    frame_time: float
    values: np.ndarray  # (F, C) channel values in file order
    path: Path

    @property
    def fps(self) -> float:
        """Frames per second; ``Frame Time`` is often written with few digits (.0083333 for 1/120 s), so a
        rate within 0.01% of a whole number is taken as that number."""
        rate = 1.0 / self.frame_time
        return float(round(rate)) if abs(rate - round(rate)) < 1e-4 * rate else rate

    def __len__(self) -> int:
        return len(self.values)

    @property
    def point_names(self) -> list[str]:
        """Names of the points :meth:`positions` returns, one per node."""
        return [n.name for n in self.nodes]

    def _channel_columns(self) -> list[range]:
        columns, start = [], 0
        for node in self.nodes:
            columns.append(range(start, start + len(node.channels)))
            start += len(node.channels)
        return columns

    def local_rotations(self) -> np.ndarray:
        """Per-node rotation from its rotation channels: (F, nodes, 3, 3); identity without channels."""
        frames = len(self.values)
        out = np.broadcast_to(np.eye(3), (frames, len(self.nodes), 3, 3)).copy()
        for j, (node, cols) in enumerate(zip(self.nodes, self._channel_columns())):
            rot_cols = [c for c, ch in zip(cols, node.channels) if ch in ROTATION_CHANNELS]
            if rot_cols:
                axes = "".join(ROTATION_CHANNELS[ch] for ch in node.channels if ch in ROTATION_CHANNELS)
                # Upper-case axes = intrinsic: R = R_axis1(a1) @ R_axis2(a2) @ R_axis3(a3).
                out[:, j] = Rotation.from_euler(axes, self.values[:, rot_cols], degrees=True).as_matrix()
        return out

    def local_translations(self) -> np.ndarray:
        """Per-node translation from its position channels: (F, nodes, 3); zeros without them."""
        out = np.zeros((len(self.values), len(self.nodes), 3))
        for j, (node, cols) in enumerate(zip(self.nodes, self._channel_columns())):
            for c, ch in zip(cols, node.channels):
                if ch in POSITION_CHANNELS:
                    out[:, j, POSITION_CHANNELS[ch]] = self.values[:, c]
        return out

    def positions(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
        """World position of every node (F, nodes, 3) from (F, nodes, 3, 3) rotations and (F, nodes, 3)
        translations (as :meth:`local_rotations` / :meth:`local_translations`, possibly resampled)."""
        frames = rotations.shape[0]
        glob = np.empty((frames, len(self.nodes), 3, 3))
        pos = np.empty((frames, len(self.nodes), 3))
        for j, node in enumerate(self.nodes):  # parents always come before their children
            local = node.offset + translations[:, j]  # (F, 3)
            if node.parent < 0:
                glob[:, j] = rotations[:, j]
                pos[:, j] = local
            else:
                glob[:, j] = glob[:, node.parent] @ rotations[:, j]
                pos[:, j] = pos[:, node.parent] + np.einsum("fij,fj->fi", glob[:, node.parent], local)
        return pos


class _Tokens:
    """Whitespace tokens of the HIERARCHY block, each with its line number."""

    def __init__(self, path: Path, lines: list[str]) -> None:
        self.path = path
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0
        self.last_line = len(lines)

    def error(self, message: str, line: int | None = None) -> BvhError:
        return BvhError(f"{self.path}, line {line if line is not None else self.last_line}: {message}")

    def next(self, expected: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"unexpected end of file, expected {expected}")
        self.pos += 1
        return self.items[self.pos - 1]

    def expect(self, word: str, context: str) -> int:
        tok, line = self.next(f"'{word}' {context}")
        if tok != word:
            raise self.error(f"expected '{word}' {context}, found '{tok}'", line)
        return line

    def number(self, context: str) -> float:
        tok, line = self.next(f"a number {context}")
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"expected a number {context}, found '{tok}'", line) from None
        if not np.isfinite(value):
            raise self.error(f"expected a finite number {context}, found '{tok}'", line)
        return value

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None


def _parse_node(tokens: _Tokens, name: str, parent: int, nodes: list[BvhNode]) -> None:
    """Parse ``{ OFFSET .. CHANNELS .. children }`` of joint ``name`` (its keyword and name already read)."""
    tokens.expect("{", f"after joint '{name}'")
    tokens.expect("OFFSET", f"in joint '{name}'")
    offset = np.array([tokens.number(f"(OFFSET of joint '{name}')") for _ in range(3)])
    tokens.expect("CHANNELS", f"after the OFFSET of joint '{name}'")
    count_tok, count_line = tokens.next(f"the channel count of joint '{name}'")
    if not (count_tok.isascii() and count_tok.isdigit()):
        raise tokens.error(f"expected the channel count of joint '{name}', found '{count_tok}'", count_line)
    channels = []
    for _ in range(int(count_tok)):
        ch, line = tokens.next(f"a channel name of joint '{name}'")
        if ch not in POSITION_CHANNELS and ch not in ROTATION_CHANNELS:
            raise tokens.error(f"joint '{name}': unknown channel '{ch}' (expected one of "
                               f"{sorted(POSITION_CHANNELS) + sorted(ROTATION_CHANNELS)})", line)
        channels.append(ch)
    if any(n.name == name for n in nodes):
        raise tokens.error(f"joint name '{name}' used twice")
    index = len(nodes)
    nodes.append(BvhNode(name, parent, offset, tuple(channels)))
    while True:
        tok, line = tokens.next(f"JOINT, End Site or '}}' in joint '{name}'")
        if tok == "}":
            return
        if tok == "JOINT":
            child, _ = tokens.next("a joint name after JOINT")
            _parse_node(tokens, child, index, nodes)
        elif tok == "End":
            tokens.expect("Site", "after 'End'")
            tokens.expect("{", f"after End Site of joint '{name}'")
            tokens.expect("OFFSET", f"in End Site of joint '{name}'")
            end_offset = np.array([tokens.number(f"(OFFSET of End Site of '{name}')") for _ in range(3)])
            tokens.expect("}", f"closing End Site of joint '{name}'")
            end_name = f"{name}_end"
            if any(n.name == end_name for n in nodes):
                raise tokens.error(f"joint '{name}' has more than one End Site", line)
            nodes.append(BvhNode(end_name, index, end_offset, (), end_site=True))
        else:
            raise tokens.error(f"expected JOINT, End Site or '}}' in joint '{name}', found '{tok}'", line)


def _header_value(path: Path, line: str, number: int, key: str) -> str:
    if not line.startswith(key):
        raise BvhError(f"{path}, line {number}: expected '{key} <value>', found '{line.strip()[:40]}'")
    return line[len(key):].strip()


def read_bvh(path: str | Path) -> BvhMotion:
    """Parse a BVH file; raises :class:`BvhError` (file, line, what was expected) on malformed input."""
    path = Path(path)
    lines = path.read_text(errors="replace").splitlines()
    motion_at = next((i for i, line in enumerate(lines) if line.strip() == "MOTION"), None)
    tokens = _Tokens(path, lines if motion_at is None else lines[:motion_at])
    tokens.expect("HIERARCHY", "at the start of the file")
    tokens.expect("ROOT", "after HIERARCHY")
    root, _ = tokens.next("the root joint's name")
    nodes: list[BvhNode] = []
    _parse_node(tokens, root, -1, nodes)
    if tokens.peek() is not None:
        tok, line = tokens.next("MOTION")
        raise tokens.error(f"expected MOTION after the root joint's '}}', found '{tok}'", line)
    if motion_at is None:
        raise tokens.error("no MOTION section (the file ends after the HIERARCHY)")
    body = [(n + 1, line) for n, line in enumerate(lines) if n > motion_at and line.strip()]
    if len(body) < 2:
        raise BvhError(f"{path}, line {len(lines)}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    frames_text = _header_value(path, body[0][1].strip(), body[0][0], "Frames:")
    time_text = _header_value(path, body[1][1].strip(), body[1][0], "Frame Time:")
    try:
        num_frames, frame_time = int(frames_text), float(time_text)
    except ValueError:
        raise BvhError(f"{path}, lines {body[0][0]}-{body[1][0]}: bad frame count '{frames_text}' or "
                       f"frame time '{time_text}'") from None
    if not 0 < frame_time < np.inf:
        raise BvhError(f"{path}, line {body[1][0]}: Frame Time must be a positive number, found {time_text}")
    rows = body[2:]
    width = sum(len(n.channels) for n in nodes)
    if len(rows) < num_frames:
        last = rows[-1][0] if rows else body[1][0]
        raise BvhError(f"{path}: 'Frames: {num_frames}' but only {len(rows)} frame lines (file ends at line "
                       f"{last}); the file looks truncated")
    if len(rows) > num_frames:
        raise BvhError(f"{path}, line {rows[num_frames][0]}: 'Frames: {num_frames}' but more frame lines follow")
    split = [line.split() for _, line in rows]
    for k, ((number, _), tokens_k) in enumerate(zip(rows, split)):
        if len(tokens_k) != width:
            raise BvhError(f"{path}, line {number}: frame {k}: expected {width} values (the channels of the "
                           f"HIERARCHY), found {len(tokens_k)}")
    try:
        values = np.array(split, dtype=np.float64).reshape(num_frames, width)  # (F, C)
    except ValueError:
        for k, ((number, _), tokens_k) in enumerate(zip(rows, split)):
            for tok in tokens_k:
                try:
                    float(tok)
                except ValueError:
                    raise BvhError(f"{path}, line {number}: frame {k}: value '{tok}' is not a number") from None
        raise
    if not np.all(np.isfinite(values)):
        k = int(np.argwhere(~np.isfinite(values))[0][0])
        raise BvhError(f"{path}, line {rows[k][0]}: frame {k}: non-finite channel value (nan, inf or beyond "
                       f"the float range); expected finite numbers")
    return BvhMotion(nodes, frame_time, values, path)
