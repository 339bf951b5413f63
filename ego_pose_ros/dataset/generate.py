"""`ego_pose generate`: a data set of synthetic egocentric takes from real walks.

One rosbag2 recording (mcap storage) per take under ``OUT/take_NNNN/``, and
``OUT/manifest.json``. The plan (which action, which subject, which split for every take) is
drawn from the seed before anything is rendered, and take i is built from its own random
stream ``default_rng([seed, i])``, so takes can be made in any order, by any number of
worker processes, and a rerun with the same arguments skips what is already there and
reproduces the same ground truth.

Splits (both in the manifest): ``split`` is 80/20 train/test by take within each subject;
``cross_subject_split`` is test for the subjects in CROSS_SUBJECT_TEST and train for the
others, for cross-subject evaluation. The real turning trials (``turns_dir``, two other CMU
subjects) are spliced into takes of every subject and both splits: a take's ``subject`` and
``source_clips`` are its walker's, ``real_turns`` names the trials and frames of the turns.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.bvh import BvhError
from ego_pose_ros.cluster import actor_map
from ego_pose_ros.dataset.record import record_take
from ego_pose_ros.dataset.take import Take, TakeRejected
from ego_pose_ros.dataset.takes import ACTIONS, REPORT_ORDER, TakeBuilder
from ego_pose_ros.dataset.turns import load_turns
from ego_pose_ros.dataset.turns import turns_dir as shipped_turns_dir
from ego_pose_ros.dataset.walks import EXCLUDED_DEFECTS, WalkFeatures
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.motion.retarget import load_motion

CROSS_SUBJECT_TEST = ("02", "05", "06")
TEST_EVERY = 5  # within a subject, every 5th take is a test take (80/20)
MAX_DRAWS = 40  # rejected draws before a take is given up
MANIFEST_VERSION = 2  # 2: real turns, pivoting capped steering


class GenerateError(ValueError):
    """Bad input to the generator: says what was expected and what was found."""


@dataclass(frozen=True)
class GenerateConfig:
    bvh_dir: str
    out: str
    takes: int
    seed: int
    actions: tuple[str, ...] = REPORT_ORDER
    workers: int = 1
    ray: str | None = None
    """Make the takes on Ray actors, on this machine ("local") or a cluster (its address;
    ego_pose_ros/cluster.py), ``workers`` of them (0: one per CPU of the cluster)."""
    width: int = 160
    height: int = 120
    compressed: bool = True
    vio_noise: bool = True
    turns_dir: str | None = str(shipped_turns_dir())
    """Folder of real turning trials (MotionBuilder-friendly CMU BVH) spliced into the takes;
    None: every turn is synthesised (pivoting, capped)."""

    def parameters(self, clips: dict[str, str], turn_clips: dict[str, str]) -> dict:
        """What makes a data set this data set (compared when resuming)."""
        return {"takes": self.takes, "seed": self.seed, "actions": list(self.actions),
                "size": [self.width, self.height], "compressed": self.compressed,
                "vio_noise": self.vio_noise, "clips": clips, "turn_clips": turn_clips,
                "version": MANIFEST_VERSION}


def _write_json_atomic(path: Path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1, sort_keys=True) + "\n")


def _clip_digests(bvh_dir: Path) -> dict[str, str]:
    files = sorted(bvh_dir.glob("*.bvh"))
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest()[:16] for f in files}


def plan(config: GenerateConfig, usable: dict[str, list[str]]) -> list[dict]:
    """Every take's action, subject and splits, from the seed alone."""
    if not usable:
        raise GenerateError("no usable clips: every clip was excluded or failed to load")
    rng = np.random.default_rng([config.seed, 2**31 - 1])
    subjects = sorted(usable)
    weights = np.array([len(usable[s]) for s in subjects], float)
    weights /= weights.sum()
    per_subject: dict[str, int] = {}
    out = []
    for i in range(config.takes):
        action = config.actions[i % len(config.actions)]
        subject = subjects[int(rng.choice(len(subjects), p=weights))]
        k = per_subject.get(subject, 0)
        per_subject[subject] = k + 1
        out.append({
            "id": f"take_{i:04d}", "index": i, "action": action, "subject": subject,
            "split": "test" if k % TEST_EVERY == TEST_EVERY - 1 else "train",
            "cross_subject_split": "test" if subject in CROSS_SUBJECT_TEST else "train",
            "seed": [config.seed, i],
        })
    return out


# -- the work of one take (runs in a worker process) -----------------------------------

_WORKER: dict = {}


def _load_clips(bvh_dir: Path):
    """Retarget every clip; returns (walk features by subject, excluded, loaded names)."""
    model = load_model()
    layout = JointLayout.from_model(model)
    walks: dict[str, list] = {}
    excluded: dict[str, list[str]] = {}
    for path in sorted(bvh_dir.glob("*.bvh")):
        try:
            motion = load_motion(path, model).motion
        except (BvhError, ValueError) as exc:
            raise GenerateError(f"cannot use clip {path}: {exc}") from exc
        bad = [d.kind for d in motion.defects if d.kind in EXCLUDED_DEFECTS]
        if bad:
            excluded[path.name] = bad
            continue
        walks.setdefault(motion.subject or path.stem, []).append(
            WalkFeatures.from_motion(motion, layout))
    return model, layout, walks, excluded


def _load_turns(turns_dir: str | None, model, layout) -> list:
    """The real turns (turns.load_turns) of ``turns_dir``, none for None."""
    if turns_dir is None:
        return []
    try:
        return load_turns(turns_dir, model, layout)
    except (BvhError, ValueError) as exc:
        raise GenerateError(f"cannot use the turning trials in {turns_dir}: {exc}") from exc


def _init_worker(bvh_dir: str, turns_dir: str | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    model, layout, walks, excluded = _load_clips(Path(bvh_dir))
    turns = _load_turns(turns_dir, model, layout)
    _WORKER.update(model=model, layout=layout, walks=walks, excluded=excluded, turns=turns,
                   builders={})


def _builder(subject: str):
    builders = _WORKER["builders"]
    if subject not in builders:
        builders[subject] = TakeBuilder(_WORKER["model"], _WORKER["layout"],
                                        _WORKER["walks"][subject], subject, _WORKER["turns"])
    return builders[subject]


def build_take(entry: dict) -> tuple[Take, int]:
    """The take of a plan entry: draws until one passes the checks (deterministic)."""
    rng = np.random.default_rng(entry["seed"])
    reasons = []
    for draw in range(MAX_DRAWS):
        try:
            return _builder(entry["subject"]).build(entry["action"], rng), draw
        except TakeRejected as exc:
            reasons.append(str(exc))
    raise GenerateError(f"{entry['id']}: no valid {entry['action']} take in {MAX_DRAWS} "
                        f"draws; last reasons: {reasons[-3:]}")


def make_take(job: tuple[dict, dict]) -> dict:
    """Build, render and record one take; returns its manifest entry."""
    entry, options = job

    t0 = time.perf_counter()
    take, rejected = build_take(entry)
    out = Path(options["out"]) / entry["id"]
    timing = record_take(out, take, entry, options, _WORKER["model"], _WORKER["layout"])
    done = dict(entry)
    done.update({
        "source_clips": sorted(set(take.source_clips)),
        "frames": take.num_frames,
        "synthetic_ranges": take.synthetic_ranges(),
        "steered_ranges": take.steered_ranges(),
        "real_turns": take.info.get("real_turns", []),
        "objects": [{"name": o.name, "kind": o.kind, "marker_id": o.marker_id}
                    for o in take.objects],
        "rejected_draws": rejected,
        "bytes": sum(f.stat().st_size for f in out.rglob("*") if f.is_file()),
        "seconds": round(time.perf_counter() - t0, 3),
        "render_fps": round(timing["render_fps"], 1),
        "path": entry["id"],
    })
    return done


def _ray_take(_state, job: tuple[dict, dict]) -> dict:
    """:func:`make_take` on a Ray actor (whose state is the worker's own, set up by
    :func:`_init_worker`)."""
    return make_take(job)


# -- the command ---------------------------------------------------------------------

def _checked_inputs(config: GenerateConfig) -> dict:
    """The run's parameters (what a resumed run must match), after every argument and the
    output folder are checked; GenerateError says what was expected and found."""
    bvh_dir, out = Path(config.bvh_dir), Path(config.out)
    if not bvh_dir.is_dir():
        raise GenerateError(f"--bvh-dir {bvh_dir}: expected a folder of BVH files, found "
                            f"{'a file' if bvh_dir.exists() else 'nothing'}")
    clips = _clip_digests(bvh_dir)
    if not clips:
        raise GenerateError(f"--bvh-dir {bvh_dir}: expected BVH files (*.bvh), found none")
    turn_clips = {}
    if config.turns_dir is not None:
        turns_dir = Path(config.turns_dir)
        turn_clips = _clip_digests(turns_dir) if turns_dir.is_dir() else {}
        if not turn_clips:
            found = "no BVH files" if turns_dir.is_dir() else "nothing"
            raise GenerateError(f"turns_dir {turns_dir}: expected a folder of BVH turning "
                                f"trials, found {found}")
    if config.takes < 1:
        raise GenerateError(f"--takes must be at least 1, found {config.takes}")
    unknown = [a for a in config.actions if a not in ACTIONS]
    if unknown or not config.actions:
        raise GenerateError(f"--actions: expected some of {','.join(ACTIONS)}, found "
                            f"{','.join(config.actions) or 'none'}")
    if config.width < 160 or config.height < 120:
        raise GenerateError(f"--size must be at least 160x120, found "
                            f"{config.width}x{config.height}")
    params = config.parameters(clips, turn_clips)
    manifest_path = out / "manifest.json"
    if out.exists() and not out.is_dir():
        raise GenerateError(f"--out {out}: expected a folder, found a file")
    if out.is_dir() and any(out.iterdir()):
        if not manifest_path.is_file():
            raise GenerateError(f"--out {out} holds files but no manifest.json: not a data set "
                                "of this tool; choose an empty or new folder")
        try:
            old = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise GenerateError(f"{manifest_path}: unreadable manifest: {exc}") from exc
        if old.get("parameters") != params:
            diff = sorted(k for k in params if old.get("parameters", {}).get(k) != params[k])
            raise GenerateError(f"--out {out} holds a different data set (differs in "
                                f"{', '.join(diff)}); choose another folder or the same "
                                "arguments to resume it")
    return params


def generate(config: GenerateConfig, progress: bool = True) -> dict:
    """Make (or finish) the data set; returns the manifest."""
    params = _checked_inputs(config)
    bvh_dir, out = Path(config.bvh_dir), Path(config.out)
    manifest_path = out / "manifest.json"
    out.mkdir(parents=True, exist_ok=True)

    _init_worker(str(bvh_dir), config.turns_dir)
    usable = {s: sorted({src for w in ws for src in w.source})
              for s, ws in _WORKER["walks"].items()}
    entries = plan(config, usable)
    manifest = {"parameters": params, "excluded_clips": _WORKER["excluded"],
                "usable_clips": usable,
                "turns": [t.stats() for t in _WORKER["turns"]],
                "cross_subject_test": list(CROSS_SUBJECT_TEST), "takes": [],
                "created_by": "ego_pose generate"}
    old_done = {}
    if manifest_path.is_file():
        old_done = {t["id"]: t for t in json.loads(manifest_path.read_text()).get("takes", [])
                    if "bytes" in t}
    todo, done = [], []
    for e in entries:
        if (out / e["id"]).is_dir() and e["id"] in old_done:
            done.append(old_done[e["id"]])
        else:
            if (out / e["id"]).exists():  # recorded but not in the manifest: redo it
                shutil.rmtree(out / e["id"])
            todo.append(e)
    manifest["takes"] = sorted(done + [dict(e, status="pending") for e in todo],
                               key=lambda t: t["index"])
    _write_json_atomic(manifest_path, manifest)
    options = {"out": str(out), "width": config.width, "height": config.height,
               "compressed": config.compressed, "vio_noise": config.vio_noise}
    jobs = [(e, options) for e in todo]
    results = {t["id"]: t for t in done}
    bar = tqdm(total=len(entries), initial=len(done), unit="take", disable=not progress)

    def finish(result: dict) -> None:
        results[result["id"]] = result
        manifest["takes"] = sorted(
            [results.get(e["id"], dict(e, status="pending")) for e in entries],
            key=lambda t: t["index"])
        _write_json_atomic(manifest_path, manifest)
        bar.update(1)

    if config.ray is not None:
        for result in actor_map(_init_worker, (str(bvh_dir), config.turns_dir), _ray_take,
                                jobs, config.workers or None, config.ray, ordered=False):
            finish(result)
    elif config.workers <= 1:
        for job in jobs:
            finish(make_take(job))
    else:
        ctx = mp.get_context("spawn")  # EGL contexts do not survive fork
        with ctx.Pool(config.workers, initializer=_init_worker,
                      initargs=(str(bvh_dir), config.turns_dir)) as pool:
            for result in pool.imap_unordered(make_take, jobs):
                finish(result)
    bar.close()
    return manifest
