"""The Motion type: a humanoid trajectory at a fixed frame rate, with where it came from."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ego_pose_ros.atomic import replacing


@dataclass(frozen=True)
class Defect:
    """A problem found in source data, and what the loader did about it.

    kind: a short machine-readable name (root_jump, pose_jump, euler_flip, uneven_floor, ...).
    frames: the source-file frame indices concerned (first and last), or empty.
    detail: what was measured, in words and numbers.
    action: what the loader did (trimmed, split, reported only, ...).
    """

    kind: str
    frames: tuple[int, ...]
    detail: str
    action: str

    def to_dict(self) -> dict:
        return {"kind": self.kind, "frames": list(self.frames), "detail": self.detail,
                "action": self.action}


@dataclass
class Motion:
    """A humanoid motion: qpos and qvel (MuJoCo layout, see humanoid.layout) at ``fps``.

    source_frames: the source file's frame index (at its own rate) of each frame here,
    possibly fractional after resampling.
    """

    name: str
    qpos: np.ndarray  # (T, nq)
    qvel: np.ndarray  # (T, nv)
    fps: float
    source: str = ""
    subject: str = ""
    source_frames: np.ndarray = field(default_factory=lambda: np.zeros(0))
    defects: list[Defect] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    def save(self, path: str | Path) -> None:
        """Write to ``path`` (.npz) atomically: a temporary file, then a rename."""
        path = Path(path)
        meta = {"name": self.name, "fps": self.fps, "source": self.source,
                "subject": self.subject, "defects": [d.to_dict() for d in self.defects]}
        with replacing(path) as tmp:
            np.savez(tmp, qpos=self.qpos, qvel=self.qvel, source_frames=self.source_frames,
                     meta=np.array(json.dumps(meta)))

    @classmethod
    def load(cls, path: str | Path) -> "Motion":
        with np.load(path, allow_pickle=False) as f:
            missing = {"qpos", "qvel", "source_frames", "meta"} - set(f.files)
            if missing:
                raise ValueError(f"{path}: not a saved Motion, missing arrays {sorted(missing)}")
            meta = json.loads(str(f["meta"]))
            defects = [Defect(d["kind"], tuple(d["frames"]), d["detail"], d["action"])
                       for d in meta["defects"]]
            return cls(meta["name"], f["qpos"], f["qvel"], meta["fps"], meta["source"],
                       meta["subject"], f["source_frames"], defects)

    def describe(self) -> dict:
        return {"name": self.name, "frames": self.num_frames, "fps": self.fps,
                "duration_s": round(self.duration_s, 4), "source": self.source,
                "subject": self.subject, "defects": [asdict(d) for d in self.defects]}
