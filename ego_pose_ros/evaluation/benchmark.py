"""`ego_pose evaluate`: PoseReg, EgoPose, ours and ours fine-tuned on a split, in one harness.

Every method runs a take as it would online (evaluation/evaluate_policy.py): the shipped regressor's
kinematic pose from the take's flow, the objects placed from the marker estimator's tracks
(dynamics/objects.py),
falls reset to the kinematic pose. PoseReg is that kinematic pose itself; EgoPose and ours
run their policy in the simulator; ours fine-tuned first fine-tunes ours on the take's own
recording (sensors only: VIO and images, no ground truth; dynamics/finetune.py) and then runs
the result. Each fine-tuned checkpoint and each take's numbers are kept under OUT, so an
interrupted evaluation resumes where it stopped.

Tables (OUT/RESULTS.md, every number also in OUT/results.json):
- single-subject: the split's takes (``split_key`` "split": every subject is in both train
  and test); cross-subject: with ``split_key`` "cross_subject_split", the held-out subjects'
  takes, for models trained on that split's train set (``split_key`` in their training
  configs). A single-subject run can take a cross-subject run's results.json
  (``cross_subject``) for its cross-subject table; without one, that table is the subset of
  its takes whose subjects are held out, and says what the models saw;
- the ablation on the first ``ablation_takes`` takes of each interaction action: the action
  (absolute PD target, EgoPose, vs residual, ours), no fine-tuning, and fine-tuning with
  each reward subset;
- E_mpjpe, foot skating, penetration, interaction success (evaluation/interaction.py) and
  fall resets per method and action.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

from ego_pose_ros.atomic import save_arrays_atomic, write_text_atomic
from ego_pose_ros.cluster import actor_map
from ego_pose_ros.dataset.reader import load_manifest, read_take, take_paths
from ego_pose_ros.dataset.takes import INTERACTIONS, REPORT_ORDER
from ego_pose_ros.dynamics import finetune as ft
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import targets
from ego_pose_ros.dynamics.balance import BalanceGains
from ego_pose_ros.dynamics.failsafe import OFF
from ego_pose_ros.dynamics.loop import run_take
from ego_pose_ros.dynamics.policy import OURS_CHECKPOINT, PolicyRunner
from ego_pose_ros.dynamics.reference import (TakeReference, checkpoint_digest, object_estimates,
                                             reference_paths)
from ego_pose_ros.dynamics.run_state import plain_values
from ego_pose_ros.evaluation.bench import machine
from ego_pose_ros.evaluation.finetune_curves import finetune_cost, write_curves
from ego_pose_ros.evaluation.provenance import cross_subject_run, trained_on
from ego_pose_ros.evaluation.rows import ABLATION_ROWS, METHODS, aggregate_rows, method_row
from ego_pose_ros.evaluation.strips import write_comparison
from ego_pose_ros.evaluation.tables import format_results
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import humanoid_xml_path, load_model
from ego_pose_ros.scene.objects import SceneObject

EGOPOSE_CHECKPOINT = OURS_CHECKPOINT.with_name("policy_egopose.pt")
ACTIONS = REPORT_ORDER
# name -> (fine-tuning reward terms, adaptive lambda); None: not fine-tuned
FINETUNE_VARIANTS = {
    "head_only": (ft.HEAD_TERMS, False),
    "head_kin": (ft.HEAD_TERMS + ("r_p_kin",), False),
    "head_action": (ft.HEAD_TERMS + ("r_a",), False),
    "head_both": (ft.FT_TERMS, False),
    "full_lambda": (ft.FT_TERMS, True),
}


@dataclasses.dataclass(frozen=True)
class BenchmarkConfig:
    split: str = "test"
    split_key: str = "split"
    """The manifest's split that ``split`` selects from: "split" or "cross_subject_split"."""
    takes: int | None = None
    """Only the first K takes of the split (after the action filter)."""
    actions: tuple[str, ...] | None = None
    """Only takes of these actions (None: every action)."""
    ablation_takes: int = 1
    """Fine-tuning ablation on the first N takes of each interaction action."""
    finetune: ft.FinetuneConfig = ft.FinetuneConfig()
    finetune_enabled: bool = True
    media: bool = True
    """A side-by-side video and JPEG strip of each ablation take (OUT/media)."""
    media_stride: int = 1
    """Every n-th frame in the media (the software renderer's 16 ms per panel and frame is
    most of a small run's time)."""


class Harness:
    def __init__(self, data_dir: Path, out: Path, config: BenchmarkConfig,
                 policy: str | Path | None, egopose: str | Path | None,
                 kinematic: str | Path | None, log=print, rfc: str | Path | None = None,
                 imitation: str | Path | None = None):
        self.data_dir, self.out, self.config, self.log = Path(data_dir), Path(out), config, log
        self.model = load_model()
        self.layout = JointLayout.from_model(self.model)
        self.policy = Path(policy or OURS_CHECKPOINT)
        self.egopose = Path(egopose or EGOPOSE_CHECKPOINT)
        self.kinematic = kinematic
        self.runners = {"egopose": PolicyRunner.from_checkpoint(self.egopose, self.layout),
                        "ours": PolicyRunner.from_checkpoint(self.policy, self.layout)}
        if self.runners["ours"].mean is None or self.runners["egopose"].mean is None:
            raise ValueError("both policies must be trained checkpoints")
        self.rfc = Path(rfc) if rfc else None
        if self.rfc is not None:
            self.runners["ours_rfc"] = PolicyRunner.from_checkpoint(self.rfc, self.layout)
            if self.runners["ours_rfc"].variant != "ours_rfc":
                raise ValueError(f"{rfc}: expected an ours_rfc checkpoint, found "
                                 f"{self.runners['ours_rfc'].variant}")
        self.imitation = (PolicyRunner.from_checkpoint(imitation, self.layout) if imitation
                          else None)
        if self.imitation is not None and self.imitation.mean is None:
            raise ValueError(f"{imitation}: expected a trained policy checkpoint")
        # PD tracking of the truth with no fail-safe, plain and with the balance feedback:
        # their physical falls say how performable the ground truth is (a fall puts it back
        # on the truth of that frame)
        tracking = dataclasses.replace(self.runners["ours"].env_config, failsafe=OFF)
        self.tracker = PolicyRunner(None, self.layout, tracking)
        self.balanced = PolicyRunner(None, self.layout, tracking, balance=BalanceGains())
        # the models and the body behind each cached take: a rerun into OUT with another
        # checkpoint or humanoid recomputes the take instead of keeping the old rows
        self.digests = {name: checkpoint_digest(p) for name, p in (
            ("ours", self.policy), ("egopose", self.egopose), ("ours_rfc", self.rfc),
            ("ground_truth_policy", imitation), ("kinematic", kinematic)) if p}
        self.digests.setdefault("kinematic", "shipped")
        for name, text in (("balance", json.dumps(BalanceGains().to_dict(), sort_keys=True)),
                           ("humanoid", humanoid_xml_path().read_text())):
            self.digests[name] = hashlib.sha256(text.encode()).hexdigest()[:12]

    @functools.cached_property
    def pretrained(self) -> dict:
        """The payload every fine-tuning of this run starts from, loaded once."""
        return pol.load(self.policy)

    def finetuned(self, path: Path, variant: str, target: targets.RecordingTarget) -> Path:
        """The fine-tuned checkpoint of a take (made once, then reused), tuned on ``target``:
        the arrays the take is scored on."""
        ckpt = self.out / "finetuned" / path.name / f"{variant}.pt"
        if ckpt.is_file():
            if self.config.finetune.accept:  # one tuned before the check: check it now
                ft.accept_or_revert(ckpt, self.pretrained, target)
            return ckpt
        terms, lam = FINETUNE_VARIANTS[variant]
        cfg = dataclasses.replace(self.config.finetune, terms=terms, adaptive_lambda=lam)
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        ft.finetune(path, self.policy, ckpt, cfg, self.kinematic, log=lambda *_: None,
                    target=target)
        self.log(f"  fine-tuned {path.name} ({variant}) in {time.monotonic() - t0:.0f} s")
        return ckpt

    def take(self, path: Path, ref_path: Path, variants: tuple[str, ...],
             seed_ref_path: Path | None = None) -> dict:
        """``ref_path``: the take's reference with VIO-placed kinematic targets;
        ``seed_ref_path``: the same with the seed's dead-reckoned root (the poseReg row)."""
        """Every method's row on one take (cached under OUT/takes)."""
        cache = self.out / "takes" / f"{path.name}.json"
        poses = cache.with_suffix(".qpos.npz")
        if cache.is_file() and poses.is_file():
            cached = json.loads(cache.read_text())
            made_by = cached.get("checkpoints", {})
            if set(variants) <= set(cached.get("ablation", {})) and "ground_truth_pd" in cached \
                    and set(self.runners) <= set(cached) and (
                        self.imitation is None or "ground_truth_policy" in cached) and all(
                        made_by.get(k) == v for k, v in self.digests.items()):
                return cached
            if made_by.get("ours", self.digests["ours"]) != self.digests["ours"]:
                # fine-tuned from another policy: tune again
                shutil.rmtree(self.out / "finetuned" / path.name, ignore_errors=True)
        ref = TakeReference.load(ref_path)
        objects = [SceneObject.from_description(d) for d in ref.objects]
        estimates = object_estimates(path, self.layout, self.data_dir / "cache" / "objects")
        seed = TakeReference.load(seed_ref_path) if seed_ref_path else ref
        rows = {name: method_row(self.model, self.layout, q, ref, objects, None)
                for name, q in (("poseReg", seed.kin_qpos), ("poseReg_vio", ref.kin_qpos))}
        trajectories = {"ground_truth": ref.gt_qpos, "poseReg": seed.kin_qpos,
                        "poseReg_vio": ref.kin_qpos}

        def simulate(runner: PolicyRunner, name: str) -> dict:
            boxes: dict = {}
            qpos, falls, resets = run_take(runner, ref, estimates, object_positions=boxes)
            trajectories[name] = qpos
            return method_row(self.model, self.layout, qpos, ref, objects, boxes, falls,
                              resets, runner)

        # the truth as the target: PD tracking alone, plain and with balance feedback
        truth = ref.with_true_targets(self.layout)
        true_tracks = ref.true_object_tracks()  # the objects where they are
        for row, tracker in (("ground_truth_pd", self.tracker),
                             ("ground_truth", self.balanced)):
            boxes = {}
            qpos, falls, _ = run_take(tracker, truth, true_tracks, object_positions=boxes)
            trajectories[f"{row}_tracked"] = qpos
            rows[row] = method_row(self.model, self.layout, qpos, ref, objects, boxes, falls)
        if self.imitation is not None:  # the truth as the target of a controller with balance
            boxes = {}
            qpos, falls, resets = run_take(self.imitation, truth, true_tracks,
                                           object_positions=boxes)
            trajectories["ground_truth_policy"] = qpos
            rows["ground_truth_policy"] = method_row(self.model, self.layout, qpos, ref,
                                                     objects, boxes, falls, resets,
                                                     self.imitation)

        for name, runner in self.runners.items():
            rows[name] = simulate(runner, name)
        ablation = {}
        if self.config.finetune_enabled:
            # tuned on the arrays it is scored on (the loop's targets, sensors only)
            target = targets.target_from_reference(
                self.model, self.layout, ref, estimates,
                read_take(path, self.layout, images=False).vio_linear_velocity, seed.kin_qpos)
            for variant in dict.fromkeys(("full_lambda", *variants)):
                ckpt = self.finetuned(path, variant, target)
                runner = PolicyRunner.from_checkpoint(ckpt, self.layout)
                ablation[variant] = simulate(runner, f"finetuned_{variant}")
            rows["ours_finetuned"] = ablation["full_lambda"]
            trajectories["ours_finetuned"] = trajectories.pop("finetuned_full_lambda")
        entry = {"id": ref.take_id, "action": ref.action, **rows,
                 "ablation": {k: v for k, v in ablation.items() if k in variants},
                 "checkpoints": self.digests}
        save_arrays_atomic(poses, trajectories, compressed=True)
        write_text_atomic(cache, json.dumps(entry, indent=1))
        return entry

    def media(self, path: Path, ref_path: Path) -> tuple[Path, Path]:
        """The take's side-by-side video and strip: the ground truth and every method."""
        ref = TakeReference.load(ref_path)
        poses = self.out / "takes" / f"{path.name}.qpos.npz"
        folder = self.out / "media"
        folder.mkdir(parents=True, exist_ok=True)
        video, strip = folder / f"{path.name}_{ref.action}.mp4", folder / f"{path.name}_{ref.action}.jpg"
        # a resumed run keeps media rendered from the same trajectories (the strip is written
        # after the video, so a strip newer than the trajectories means both are whole)
        if video.is_file() and strip.is_file() and \
                strip.stat().st_mtime >= poses.stat().st_mtime:
            return video, strip
        with np.load(poses) as z:
            qpos = {k: z[k] for k in ("ground_truth", *METHODS) if k in z.files}
        write_comparison(video, strip, [SceneObject.from_description(d) for d in ref.objects],
                         qpos, self.layout.nq, stride=self.config.media_stride)
        return video, strip


def _quiet(*_) -> None:
    """The log of a harness on a Ray actor (the driver logs each take)."""


def _take_job(harness: Harness, job: tuple) -> dict:
    """:meth:`Harness.take` of one job on a Ray actor."""
    return harness.take(*job)


def _selected_takes(data_dir: Path, config: BenchmarkConfig
                    ) -> tuple[str | None, list[Path], dict]:
    """The split's selector (None for all), its takes (of the actions asked for, at most
    ``takes``) and the manifest's entry of every take by name; ValueError naming what is
    missing."""
    sel = None if config.split == "all" else config.split
    paths = take_paths(data_dir, sel, config.split_key)
    manifest = {t["path"]: t for t in load_manifest(data_dir)["takes"]}
    if config.actions:
        unknown = set(config.actions) - set(ACTIONS)
        if unknown:
            raise ValueError(f"actions must be among {ACTIONS}, found {sorted(unknown)}")
        paths = [p for p in paths if manifest[p.name]["action"] in config.actions]
    if config.takes:
        paths = paths[:config.takes]
    if not paths:
        raise ValueError(f"{data_dir}: no takes in split {config.split!r}"
                         + (f" of the actions {config.actions}" if config.actions else ""))
    return sel, paths, manifest


def _take_jobs(paths: list[Path], refs: list, seed_by_name: dict, manifest: dict,
               config: BenchmarkConfig, log) -> tuple[list[tuple], set[str]]:
    """One job per take (the first ``ablation_takes`` of each interaction with the
    fine-tuning ablation), and the first take of each action."""
    per_action_seen: dict[str, int] = {}
    first_of_action: set[str] = set()
    jobs = []
    for k, (path, ref_path) in enumerate(zip(paths, refs)):
        action = manifest[path.name]["action"]
        n = per_action_seen.get(action, 0)
        per_action_seen[action] = n + 1
        if n == 0:
            first_of_action.add(path.name)
        variants = tuple(FINETUNE_VARIANTS) if (config.finetune_enabled and action in INTERACTIONS
                                                and n < config.ablation_takes) else ()
        log(f"[{k + 1}/{len(paths)}] {path.name} ({action})"
            + (" with the fine-tuning ablation" if variants else ""))
        jobs.append((path, ref_path, variants, seed_by_name[path.name]))
    return jobs, first_of_action


def _tables(entries: list[dict], config: BenchmarkConfig, cross_run: dict | None) -> dict:
    """Every method's rows per action, the cross-subject block and the ablation."""
    methods = [m for m in METHODS if all(m in e for e in entries)]
    result = {m: aggregate_rows([(e["action"], e[m]) for e in entries]) for m in methods}
    held_out = [e for e in entries if e["cross_subject_split"] == "test"]
    if cross_run is not None:
        result["cross_subject"] = {m: cross_run[m] for m in METHODS if m in cross_run}
    elif config.split_key == "cross_subject_split":
        result["cross_subject"] = {m: result[m] for m in methods}
    else:
        result["cross_subject"] = {m: aggregate_rows([(e["action"], e[m]) for e in held_out])
                                   for m in methods} if held_out else {}
    ablated = [e for e in entries if e["ablation"]]
    ablation = {}
    if ablated:
        sources = {"pd_target": lambda e: e["egopose"], "residual": lambda e: e["ours"]}
        for name, _ in ABLATION_ROWS:
            get = sources.get(name, lambda e, n=name: e["ablation"][n])
            ablation[name] = aggregate_rows([(e["action"], get(e)) for e in ablated])
    result["ablation"] = ablation
    return result


def evaluate_benchmark(data_dir: str | Path, out: str | Path,
                       config: BenchmarkConfig = BenchmarkConfig(),
                       policy: str | Path | None = None, egopose: str | Path | None = None,
                       kinematic: str | Path | None = None, command: str = "",
                       log=print, cross_subject: str | Path | None = None,
                       rfc: str | Path | None = None,
                       imitation: str | Path | None = None, ray: str | None = None,
                       ray_workers: int | None = None) -> dict:
    """``cross_subject``: the results.json of a cross-subject run (``split_key``
    "cross_subject_split", its own models), shown as this run's cross-subject table;
    ``rfc``: an ours_rfc checkpoint, run as one more method; ``imitation``: a policy trained
    on true targets, run on the truth (the ground_truth_policy row); ``ray``: the takes on
    ``ray_workers`` Ray actors (ego_pose_ros/cluster.py), each with its own harness, on this
    machine ("local") or a cluster (its address), the same per-take files and numbers."""
    data_dir, out = Path(data_dir), Path(out)
    cross_run = cross_subject_run(cross_subject) if cross_subject else None
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    sel, paths, manifest = _selected_takes(data_dir, config)
    refs = reference_paths(data_dir, sel, kinematic, split_key=config.split_key)
    seed_refs = reference_paths(data_dir, sel, kinematic, split_key=config.split_key,
                                anchor="none")
    by_name = {Path(r).name.split(".")[0]: r for r in refs}
    seed_by_name = {Path(r).name.split(".")[0]: r for r in seed_refs}
    refs = [by_name[p.name] for p in paths]
    harness_args = (data_dir, out, config, policy, egopose, kinematic, log, rfc, imitation)
    harness = Harness(*harness_args)
    jobs, first_of_action = _take_jobs(paths, refs, seed_by_name, manifest, config, log)
    if ray is None:
        done = (harness.take(*job) for job in jobs)
    else:
        # an actor holds the CPUs its fine-tunings' rollout workers use
        cpus = max(1, config.finetune.ppo.workers) if config.finetune_enabled else 1
        done = actor_map(Harness, harness_args[:6] + (_quiet,) + harness_args[7:], _take_job,
                         jobs, ray_workers, ray, cpus=cpus)
    entries = []
    for (path, *_), entry in zip(jobs, done):
        entry["cross_subject_split"] = manifest[path.name].get("cross_subject_split")
        entry["subject"] = manifest[path.name].get("subject")
        entries.append(entry)
    media = []
    if config.media:
        for path, ref_path in zip(paths, refs):
            if any(e["id"] == path.name and e["ablation"] for e in entries) or (
                    not config.finetune_enabled and path.name in first_of_action):
                media += [str(p.relative_to(out)) for p in harness.media(path, ref_path)]
    result = _tables(entries, config, cross_run)
    # what each fine-tuning cost, and the ablation takes' curves
    variants = tuple(FINETUNE_VARIANTS) if config.finetune_enabled else ()
    result["finetune_cost"] = finetune_cost(out, [e["id"] for e in entries], variants)
    curves = [str(c.relative_to(out)) for e in entries if e["ablation"]
              if (c := write_curves(out, e["id"], variants))]
    result["meta"] = {
        "command": command, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "data": str(data_dir), "split": config.split, "split_key": config.split_key,
        "takes": len(entries),
        "actions": list(config.actions) if config.actions else None,
        "ablation_takes": [e["id"] for e in entries if e["ablation"]],
        "cross_subject_takes": [e["id"] for e in entries if e["cross_subject_split"] == "test"],
        "media": media, "finetune_curves": curves,
        "cross_subject_run": cross_run["meta"] | {"results": str(cross_subject)}
        if cross_run is not None else None,
        "finetune": plain_values(dataclasses.asdict(config.finetune))
        if config.finetune_enabled else None,
        "policy": str(harness.policy), "egopose": str(harness.egopose),
        "rfc": str(harness.rfc) if harness.rfc else None,
        "imitation": str(imitation) if imitation else None,
        "kinematic": str(kinematic) if kinematic else None,
        "models_trained_on": trained_on(harness.policy, harness.egopose, kinematic,
                                        harness.rfc, imitation),
        "machine": f"{machine()['cpu']}, {machine()['cores']} cores",
        "wall_s": round(time.monotonic() - t_start, 1)}
    result["per_take"] = entries
    write_text_atomic(out / "results.json", json.dumps(result, indent=1))
    write_text_atomic(out / "RESULTS.md", format_results(result))
    return result

