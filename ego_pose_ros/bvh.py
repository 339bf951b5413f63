"""BVH reading and the BVH skeleton's own forward kinematics.

A BVH file has a HIERARCHY section (a tree of joints, each with an OFFSET from its parent and a
list of CHANNELS) and a MOTION section (a frame count, a frame time and one line of channel
values per frame). Rotation channels are applied in the order they are listed, as intrinsic
rotations: ``Zrotation Xrotation Yrotation`` means ``R = Rz @ Rx @ Ry`` (column vectors). Angles
are degrees; lengths are whatever unit the file uses (centimetres for the CMU files).

Every malformed input raises :class:`BvhError` naming the file, the line and what was expected.
Nothing here knows about MuJoCo or about the humanoid; see :mod:`ego_pose_ros.motion.retarget`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


class BvhError(ValueError):
    """A BVH file that cannot be read: says which file, which line, what was expected."""

    def __init__(self, path: str | Path, line: int | None, message: str):
        self.path = str(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


@dataclass
class BvhJoint:
    """One joint of the hierarchy. ``offset`` is in the file's units, in the parent's frame."""

    name: str
    parent: int  # index into BvhSkeleton.joints, -1 for the root
    offset: np.ndarray
    channels: tuple[str, ...]
    channel_start: int  # column of the first channel in a frame line
    end_site: np.ndarray | None = None  # offset of an End Site child, if any

    @property
    def rotation_order(self) -> str:
        """The rotation channels' axes in file order, e.g. ``"ZXY"``."""
        return "".join(c[0] for c in self.channels if c in ROTATION_CHANNELS)


@dataclass
class BvhSkeleton:
    joints: list[BvhJoint] = field(default_factory=list)

    @property
    def num_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def index(self, name: str) -> int:
        for i, joint in enumerate(self.joints):
            if joint.name == name:
                return i
        raise KeyError(f"no joint named {name!r}; joints are {[j.name for j in self.joints]}")

    def children(self, index: int) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent == index]

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint centres in the rest pose (every rotation zero, root at the origin),
        in the file's units and axes."""
        pos = np.zeros((len(self.joints), 3))
        for i, joint in enumerate(self.joints):
            pos[i] = joint.offset + (pos[joint.parent] if joint.parent >= 0 else 0.0)
        return pos

    def rest_point(self, name: str) -> np.ndarray:
        """A joint's centre in the rest pose, or with ``"joint/end"`` the end of its End
        Site, in the file's units and axes."""
        joint, _, end = name.partition("/")
        i = self.index(joint)
        point = self.rest_positions()[i]
        if end:
            if end != "end" or self.joints[i].end_site is None:
                raise KeyError(f"joint {joint!r} has no End Site (asked for {name!r})")
            point = point + self.joints[i].end_site
        return point


@dataclass
class BvhClip:
    """A parsed BVH file: the skeleton, the raw channel values and the frame time."""

    path: Path
    skeleton: BvhSkeleton
    frames: np.ndarray  # (T, num_channels) raw values as in the file
    frame_time: float
    motion_line: int  # line number of the first frame, for messages about frames

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    def root_positions(self) -> np.ndarray:
        """(T, 3) root translation channels in X, Y, Z order, file units."""
        root = self.skeleton.joints[0]
        cols = [root.channel_start + root.channels.index(c) for c in POSITION_CHANNELS]
        return self.frames[:, cols]

    def local_rotations(self, joint_index: int) -> Rotation:
        """Rotations of one joint relative to its parent, one per frame."""
        joint = self.skeleton.joints[joint_index]
        order = joint.rotation_order
        if not order:
            return Rotation.identity(self.num_frames)
        cols = [joint.channel_start + joint.channels.index(f"{axis}rotation") for axis in order]
        return Rotation.from_euler(order.upper(), self.frames[:, cols], degrees=True)

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotation matrices (T, J, 3, 3) and positions (T, J, 3) of every joint.

        This is the BVH's own forward kinematics, the reference that the humanoid's
        forward kinematics is measured against.
        """
        num_joints = len(self.skeleton.joints)
        rot = np.empty((self.num_frames, num_joints, 3, 3))
        pos = np.empty((self.num_frames, num_joints, 3))
        for i, joint in enumerate(self.skeleton.joints):
            local = self.local_rotations(i).as_matrix()
            if joint.parent < 0:
                rot[:, i] = local
                pos[:, i] = self.root_positions() + joint.offset
            else:
                rot[:, i] = rot[:, joint.parent] @ local
                pos[:, i] = pos[:, joint.parent] + rot[:, joint.parent] @ joint.offset
        return rot, pos


class _Lines:
    """Token reader over a file that remembers line numbers for error messages."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()
        self.i = 0

    def error(self, message: str, line: int | None = None) -> BvhError:
        return BvhError(self.path, self.i if line is None else line, message)

    def next_tokens(self, expected: str) -> list[str]:
        while self.i < len(self.lines):
            tokens = self.lines[self.i].split()
            self.i += 1
            if tokens:
                return tokens
        raise self.error(f"file ends early: expected {expected}")


def _floats(lines: _Lines, tokens: list[str], count: int, what: str) -> np.ndarray:
    if len(tokens) != count:
        raise lines.error(f"expected {count} numbers for {what}, found {len(tokens)}: {tokens}")
    try:
        return np.array([float(t) for t in tokens])
    except ValueError:
        raise lines.error(f"expected numbers for {what}, found {tokens}") from None


def _parse_joint(lines: _Lines, skel: BvhSkeleton, name: str, parent: int, col: int) -> int:
    """Parse one joint block (after its ROOT/JOINT line); returns the next free channel column."""
    tokens = lines.next_tokens("'{'")
    if tokens != ["{"]:
        raise lines.error(f"expected '{{' after joint {name!r}, found {' '.join(tokens)!r}")
    tokens = lines.next_tokens(f"OFFSET of joint {name!r}")
    if tokens[0] != "OFFSET":
        raise lines.error(f"expected OFFSET in joint {name!r}, found {tokens[0]!r}")
    offset = _floats(lines, tokens[1:], 3, f"the OFFSET of {name!r}")
    tokens = lines.next_tokens(f"CHANNELS of joint {name!r}")
    if tokens[0] != "CHANNELS" or len(tokens) < 2:
        raise lines.error(f"expected 'CHANNELS n ...' in joint {name!r}, found {tokens!r}")
    try:
        count = int(tokens[1])
    except ValueError:
        raise lines.error(f"expected a channel count, found {tokens[1]!r}") from None
    channels = tuple(tokens[2:])
    if len(channels) != count:
        raise lines.error(f"joint {name!r} declares {count} channels but lists {len(channels)}")
    for c in channels:
        if c not in POSITION_CHANNELS + ROTATION_CHANNELS:
            raise lines.error(f"unknown channel {c!r} in joint {name!r}")
    index = len(skel.joints)
    skel.joints.append(BvhJoint(name, parent, offset, channels, col))
    col += count
    while True:
        tokens = lines.next_tokens(f"a JOINT, End Site or '}}' closing joint {name!r}")
        if tokens == ["}"]:
            return col
        if tokens[0] == "JOINT" and len(tokens) == 2:
            col = _parse_joint(lines, skel, tokens[1], index, col)
        elif tokens[:2] == ["End", "Site"]:
            if lines.next_tokens("'{'") != ["{"]:
                raise lines.error("expected '{' after End Site")
            tokens = lines.next_tokens("OFFSET of an End Site")
            if tokens[0] != "OFFSET":
                raise lines.error(f"expected OFFSET in End Site, found {tokens[0]!r}")
            skel.joints[index].end_site = _floats(lines, tokens[1:], 3, "an End Site OFFSET")
            if lines.next_tokens("'}'") != ["}"]:
                raise lines.error("expected '}' closing End Site")
        else:
            raise lines.error(f"expected JOINT, End Site or '}}', found {' '.join(tokens)!r}")


def read_bvh(path: str | Path) -> BvhClip:
    """Read a BVH file. Raises :class:`BvhError` (with file and line) on malformed input."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise BvhError(path, None, f"cannot read the file: {exc}") from exc
    lines = _Lines(path, text)
    tokens = lines.next_tokens("HIERARCHY")
    if tokens != ["HIERARCHY"]:
        raise lines.error(f"expected HIERARCHY, found {' '.join(tokens)!r}")
    tokens = lines.next_tokens("ROOT")
    if tokens[0] != "ROOT" or len(tokens) != 2:
        raise lines.error(f"expected 'ROOT name', found {' '.join(tokens)!r}")
    skel = BvhSkeleton()
    _parse_joint(lines, skel, tokens[1], -1, 0)
    root = skel.joints[0]
    if not all(c in root.channels for c in POSITION_CHANNELS):
        raise BvhError(path, None, f"the root must have X/Y/Z position channels, has "
                                   f"{root.channels}")

    tokens = lines.next_tokens("MOTION")
    if tokens != ["MOTION"]:
        raise lines.error(f"expected MOTION after the hierarchy, found {' '.join(tokens)!r}")
    tokens = lines.next_tokens("'Frames: N'")
    if tokens[0] != "Frames:" or len(tokens) != 2 or not tokens[1].isdigit():
        raise lines.error(f"expected 'Frames: N', found {' '.join(tokens)!r}")
    num_frames = int(tokens[1])
    tokens = lines.next_tokens("'Frame Time: dt'")
    if tokens[:2] != ["Frame", "Time:"] or len(tokens) != 3:
        raise lines.error(f"expected 'Frame Time: dt', found {' '.join(tokens)!r}")
    try:
        frame_time = float(tokens[2])
    except ValueError:
        raise lines.error(f"expected a frame time in seconds, found {tokens[2]!r}") from None
    if not (frame_time > 0.0 and math.isfinite(frame_time)):
        raise lines.error(f"expected a positive frame time, found {frame_time}")

    motion_line = lines.i + 1
    frames = np.empty((num_frames, skel.num_channels))
    for t in range(num_frames):
        if lines.i >= len(lines.lines) or not lines.lines[lines.i].strip():
            raise BvhError(
                path, lines.i + 1,
                f"file ends after {t} of the {num_frames} frames that the header declares",
            )
        tokens = lines.lines[lines.i].split()
        lines.i += 1
        frames[t] = _floats(lines, tokens, skel.num_channels, f"frame {t}'s channels")
        if not np.all(np.isfinite(frames[t])):
            raise lines.error(f"frame {t} holds a non-finite value (nan or inf)")
    return BvhClip(path, skel, frames, frame_time, motion_line)
