"""`ego_pose <verb>`: the package's command line, its parser and entry point; the verbs'
handlers are in ego_pose_ros/verbs.py.

Each handler imports what it needs when it runs, so that `ego_pose --help` is instant and a
verb's heavy dependencies (MuJoCo rendering, torch) load only for that verb.
"""

from __future__ import annotations

import argparse
import os
import sys

from ego_pose_ros import verbs as v
from ego_pose_ros import verbs_physics as vp
from ego_pose_ros.cluster import LOCAL
from ego_pose_ros.dynamics.action import VARIANTS


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 160x120, found "
                                         f"{text!r}") from None
    return w, h



def _policy_on_split(p: argparse.ArgumentParser, default_policy: str, default_split: str):
    """The arguments of a verb that runs a policy over a data set's split."""
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--policy", help=f"policy checkpoint (default: {default_policy})")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--split", default=default_split, choices=("train", "test", "all"))


def _add_ray(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--ray", nargs="?", const=LOCAL, metavar="ADDRESS",
                   help=f"{what}: --ray alone starts Ray on this machine, --ray auto joins "
                        "the cluster this machine belongs to, --ray ray://HOST:10001 a "
                        "remote one (docs/SCALING.md)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ego_pose",
        description="Egocentric 3D body pose with a physics-simulated humanoid (ROS 2).")
    verbs = parser.add_subparsers(dest="verb", metavar="<verb>", required=True)

    p = verbs.add_parser(
        "inspect-motion", help="validate and retarget BVH mocap; report defects and FK error",
        description="Read BVH files, report defects found and how they were handled, "
                    "retarget onto the humanoid at 30 fps and measure the FK error.")
    p.add_argument("files", nargs="+", metavar="FILE", help="BVH file(s)")
    p.add_argument("--json", action="store_true", help="print JSON (one object per FILE)")
    p.add_argument("--render", metavar="OUT.mp4", help="write an off-screen video of the clip")
    p.add_argument("--config", metavar="YAML", help="retargeting parameters (see config/)")
    p.set_defaults(func=v._inspect_motion)

    p = verbs.add_parser(
        "generate", help="synthesise egocentric takes (recordings + manifest) from BVH walks",
        description="Synthesise takes of walking, sitting, pushing and avoiding from real "
                    "BVH walks: head-camera video, VIO and ground truth, one rosbag2 (mcap) "
                    "recording per take, and manifest.json. Rerun with the same arguments to "
                    "resume.")
    p.add_argument("--bvh-dir", required=True, help="folder of BVH walks")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--takes", type=int, required=True, help="number of takes")
    p.add_argument("--seed", type=int, required=True, help="random seed")
    p.add_argument("--actions", default="sit,push,avoid,walk",
                   help="comma-separated actions, cycled over the takes (default: all four)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (default 1); with --ray, Ray actors (0: one per "
                        "CPU of the cluster)")
    _add_ray(p, "make the takes on Ray actors")
    p.add_argument("--size", type=_size, default=(160, 120), metavar="WxH",
                   help="camera image size (default 160x120)")
    p.add_argument("--raw-images", action="store_true",
                   help="write sensor_msgs/Image (rgb8) instead of JPEG CompressedImage")
    p.add_argument("--no-vio-noise", action="store_true", help="VIO equals the true camera pose")
    p.add_argument("--turns-dir", help="real turning walks (MotionBuilder-skeleton BVH) whose "
                                       "turns the takes use (default: the shipped five)")
    p.add_argument("--no-real-turns", action="store_true",
                   help="synthesised turns only (pivoting on the planted foot, rate-capped)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=v._generate)

    p = verbs.add_parser(
        "inspect-recording", help="list a recording's topics; save camera frames as PNG",
        description="Read a recording (rosbag2 folder or .mcap file): topics and message "
                    "counts, the take's description, the ArUco markers OpenCV finds in its "
                    "camera frames; optionally write some frames as PNG.")
    p.add_argument("recording", help="rosbag2 folder or .mcap file")
    p.add_argument("--frames", help="comma-separated frame numbers to save, e.g. 0,60,120")
    p.add_argument("--png-dir", help="where to write the PNGs")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=v._inspect_recording)

    p = verbs.add_parser(
        "train-kinematic", help="train the kinematic pose regressor (PoseReg) on a data set",
        description="Train PoseReg (optical flow -> CNN -> causal LSTM -> kinematic state) "
                    "on the training split of a data set made by `ego_pose generate`.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    p.add_argument("--config", help="YAML of TrainConfig fields (see config/)")
    p.add_argument("--resume", action="store_true", help="continue from --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=v._train_kinematic)

    p = verbs.add_parser(
        "train-policy", help="train the physics policy (ours or the EgoPose baseline) with PPO",
        description="PPO on the training split of a data set: the simulated humanoid imitates "
                    "the ground truth, driven by a residual on the kinematic pose from the "
                    "regressor (ours) or by absolute PD targets (egopose).")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    p.add_argument("--variant", choices=VARIANTS,
                   help="overrides the config's variant (default ours)")
    p.add_argument("--config", help="YAML of PPOConfig fields (see config/train_policy.yaml)")
    p.add_argument("--resume", action="store_true", help="continue from --out")
    p.add_argument("--init-from", help="start a new run from this checkpoint's networks (same "
                                       "variant; e.g. the imitation run's, "
                                       "config/train_policy_imitation.yaml)")
    p.add_argument("--workers", type=int,
                   help="rollout workers (overrides the config's workers)")
    _add_ray(p, "run the rollout workers as Ray actors (the same samples and checkpoint)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=v._train_policy)

    p = verbs.add_parser(
        "evaluate-policy", help="physics policy metrics and fall resets beside zero-residual PD",
        description="Run the physics policy over a split as it runs online (kinematic targets "
                    "from the regressor placed on VIO, objects from the marker estimator, falls "
                    "and the fail-safe reset to the kinematic pose) and print E_root, E_joint, "
                    "E_vel, A_accel, E_mpjpe, falls, fail-safe resets and the mean root force "
                    "and torque per action, beside PD tracking of the same targets.")
    _policy_on_split(p, "the shipped one", "test")
    p.add_argument("--takes", type=int, help="only the first K takes of the split")
    p.add_argument("--split-key", default="split", choices=("split", "cross_subject_split"),
                   help="the manifest's split: takes at random (default) or held-out "
                        "subjects (give a policy and --kinematic trained on its train set)")
    p.add_argument("--targets", choices=("kinematic", "truth"), default="kinematic",
                   help="what the policy tracks: the regressor's VIO-placed poses among the "
                        "estimated objects (default, the method online), or the ground truth "
                        "among the true objects (an imitation policy's test)")
    p.add_argument("--floor-margin", type=float, metavar="M",
                   help="run on a floor with this contact margin (m, at most 0.01) instead of "
                        "the one the policy was trained on: what a floor does to a policy "
                        "not trained for it")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._evaluate_policy)

    p = verbs.add_parser(
        "sweep-failsafe", help="measure the fail-safe's thresholds on a split",
        description="Run a policy (default: zero-residual PD) over the first takes of a split "
                    "with every pair of fail-safe thresholds (root tilt against the kinematic "
                    "pose, head camera against VIO) and print E_root, E_mpjpe, falls and "
                    "fail-safe resets per take for each.")
    _policy_on_split(p, "zero-residual PD", "train")
    p.add_argument("--takes", type=int, default=24,
                   help="the first K takes of the split (default 24; 0: all)")
    p.add_argument("--max-resets", type=float, default=12.0,
                   help="choose the lowest E_mpjpe among settings with at most this many "
                        "resets and falls per take (default 12: two a second)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=vp._sweep_failsafe)

    p = verbs.add_parser(
        "probe-policy", help="a policy's reward terms from fixed start states, step by step",
        description="Start a policy from the same states every time (take, frame, true or "
                    "kinematic start, drawn from a seed), run its mean action for a fixed "
                    "number of steps with no fail-safe, and print every reward term per step: "
                    "the training log's reward per step, without its episodes' starts and "
                    "ends (evaluation/probe.py).")
    _policy_on_split(p, "the shipped one", "train")
    p.add_argument("--starts", type=int, default=150, help="start states (default 150)")
    p.add_argument("--steps", type=int, default=15, help="control steps each (default 15)")
    p.add_argument("--seed", type=int, default=7, help="draws the start states (default 7)")
    p.add_argument("--takes", type=int, default=60,
                   help="draw from the first K takes of the split (default 60; 0: all)")
    p.add_argument("--zero-action", action="store_true",
                   help="the policy's variant with a zero action (EgoPose: its untrained a_ref)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._probe_policy)

    p = verbs.add_parser(
        "object-catalog", help="write an object catalog from recordings' /take/info",
        description="The objects the recordings' /take/info describe (shapes, markers), "
                    "without their poses, as the catalog object_pose_node and "
                    "physics_policy_node read for live input (objects_file).")
    p.add_argument("--bag", action="append", required=True,
                   help="a recording (repeat for several)")
    p.add_argument("--out", required=True, help="the catalog YAML to write")
    p.set_defaults(func=v._object_catalog)

    p = verbs.add_parser(
        "finetune-lambda", help="measure lambda_t's velocity gap on a split",
        description="The gap between the regressor's head velocity and VIO's, "
                    "|h_lv_hat - h_lv|^2, over every frame of a split, per action: its "
                    "quantiles, lambda_t = exp(-k gap) at each scale k, and the k at which the "
                    "median frame has lambda_t = 0.5 (dynamics/finetune.py).")
    p.add_argument("--data", required=True, help="data set directory (ego_pose generate)")
    p.add_argument("--split", default="train", choices=("train", "test", "all"))
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--scales", default="0.1",
                   help="comma-separated scales k to report lambda_t at (default 0.1, the "
                        "seed's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._finetune_lambda)

    p = verbs.add_parser(
        "evaluate", help="the benchmark tables: PoseReg, EgoPose, ours, ours fine-tuned",
        description="Run PoseReg, EgoPose, ours and ours fine-tuned on each take of a split "
                    "as they run online, and write OUT/results.json and OUT/RESULTS.md: the "
                    "single- and cross-subject tables, the ablation, and E_mpjpe, foot "
                    "skating, penetration, interaction success and fall resets. Fine-tuned "
                    "checkpoints and per-take numbers are kept in OUT: a rerun resumes.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--split", default="test", choices=("train", "test", "all"))
    p.add_argument("--split-key", default="split", choices=("split", "cross_subject_split"),
                   help="the manifest's split: takes at random (default) or held-out "
                        "subjects (give models trained on that split's train set)")
    p.add_argument("--cross-subject", metavar="RESULTS_JSON",
                   help="a --split-key cross_subject_split run's results.json, shown as the "
                        "cross-subject table")
    p.add_argument("--out", required=True, help="folder for results.json and RESULTS.md")
    p.add_argument("--takes", type=int, help="only the first K takes of the split")
    p.add_argument("--actions", help="only these actions, comma-separated (e.g. sit,push,avoid)")
    p.add_argument("--policy", help="our policy (default: the shipped one)")
    p.add_argument("--egopose", help="the EgoPose policy (default: the shipped one)")
    p.add_argument("--rfc", help="an ours_rfc policy (residual root forces), run as one more "
                                 "method")
    p.add_argument("--imitation", help="a policy trained on true targets "
                                       "(config/train_policy_imitation.yaml), run on the truth: "
                                       "the ground_truth_policy row")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--finetune-config", help="YAML of FinetuneConfig fields")
    p.add_argument("--finetune-minutes", type=float,
                   help="wall-clock budget of each fine-tuning run (default: the config's)")
    p.add_argument("--finetune-iterations", type=int,
                   help="PPO iterations of each fine-tuning run, within the minutes (a budget "
                        "that other load on the machine does not change)")
    p.add_argument("--ablation-takes", type=int, default=1,
                   help="fine-tuning ablation on the first N takes of each action (default 1)")
    p.add_argument("--no-finetune", action="store_true",
                   help="skip fine-tuning (no ours_finetuned row, no ablation)")
    p.add_argument("--no-media", action="store_true",
                   help="no side-by-side videos and strips (the fine-tuning curves are drawn)")
    _add_ray(p, "fine-tune and score the takes on Ray actors")
    p.add_argument("--ray-workers", type=int,
                   help="with --ray: actors (default: one per CPU of the cluster)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=v._evaluate)

    p = verbs.add_parser(
        "soak", help="the graph on a looped recording for minutes: memory, latency, drops",
        description="Loop a recording through the whole graph (bag_player loop) and report, "
                    "per node, resident memory at the start and the end and its slope, CPU "
                    "and latency p50/p95/p99, and per minute frames in and out, drops, "
                    "latency and the physics node's resets (evaluation/soak.py).")
    p.add_argument("--minutes", type=float, required=True, help="how long to run")
    p.add_argument("--rate", type=float, default=1.0, help="playback rate (default 1.0)")
    p.add_argument("--bag", help="recording to loop (default: the shipped sample)")
    p.add_argument("--policy", help="physics policy checkpoint (default: the shipped one)")
    p.add_argument("--out", default="out/soak", help="folder for the nodes' logs")
    p.add_argument("--best-effort", action="store_true",
                   help="camera and VIO best effort, as from a live driver (an input faster "
                        "than the graph is dropped, not queued)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._soak)

    p = verbs.add_parser(
        "finetune", help="fine-tune the policy on one recording against its VIO trajectory",
        description="Test-time fine-tuning (no ground truth): PPO from the pretrained policy "
                    "with the VIO head rewards, the kinematic and action regularisers and the "
                    "adaptive lambda_t, within a few minutes (config/finetune.yaml).")
    p.add_argument("--bag", required=True, help="the recording")
    p.add_argument("--policy", help="pretrained policy (default: the shipped one)")
    p.add_argument("--out", required=True, help="fine-tuned checkpoint to write (.pt)")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--config", help="YAML of FinetuneConfig fields")
    p.add_argument("--terms", help="comma-separated subset of r_hp,r_hq,r_hv,r_p_kin,r_a")
    p.add_argument("--no-lambda", action="store_true",
                   help="weight r_p_kin and r_a without lambda_t")
    p.add_argument("--quiet", action="store_true", help="no per-iteration log")
    p.set_defaults(func=v._finetune)

    p = verbs.add_parser(
        "evaluate-kinematic", help="kinematic regressor metrics beside a mean-pose reference",
        description="E_root, E_joint, E_vel, A_accel, E_mpjpe per action of PoseReg on a "
                    "split, beside the mean training pose carried along the VIO trajectory, "
                    "and how far each subject's true states lie from the checkpoint's "
                    "training states.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--ckpt", help="checkpoint (default: the shipped one)")
    p.add_argument("--split", default="test", choices=("train", "test", "all"))
    p.add_argument("--split-key", default="split", choices=("split", "cross_subject_split"),
                   help="the manifest's split: takes at random (default) or held-out subjects")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._evaluate_kinematic)

    p = verbs.add_parser(
        "run", help="run the node graph on a recording; record, score and render the estimate",
        description="Start the nodes as separate processes on a private ROS domain, replay "
                    "a recording through them, record the estimates to OUT/estimate.mcap, "
                    "score them against the ground truth (OUT/metrics.json) and render "
                    "OUT/estimate.mp4. Without --bag: the shipped sample.")
    p.add_argument("--bag", help="recording (default: bags/samples/take_0000)")
    p.add_argument("--out", default="out/run", help="output folder (default out/run)")
    p.add_argument("--rate", type=float, default=1.0,
                   help="playback rate (default 1.0); 0: as fast as the graph keeps up")
    p.add_argument("--policy", help="physics policy checkpoint (default: the shipped one)")
    p.add_argument("--finetune", nargs="?", const="offline", choices=("offline", "online"),
                   help="offline (--finetune alone): first fine-tune the policy on the "
                        "recording (OUT/finetuned.pt), then run with it; online: the physics "
                        "node adapts the policy while it runs (a worker process on a sliding "
                        "window, no ground truth), scored beside the same replay without it "
                        "(OUT/without_adaptation; metrics.json's adaptation)")
    p.add_argument("--passes", type=int,
                   help="play the recording this many times in a row, its stamps moved on "
                        "(default 1; with --finetune online 10: a 60-second replay of a "
                        "6-second sample)")
    p.add_argument("--adapt-config",
                   help="with --finetune online: the fine-tuning YAML of each adaptation "
                        "round (default: the worker's own, dynamics/adaptation.py ONLINE)")
    p.add_argument("--no-video", action="store_true", help="skip estimate.mp4")
    p.add_argument("--live", action="store_true",
                   help="estimate from live input (a camera driver and a VIO node on camera/* "
                        "and vio/odometry) until Ctrl-C, instead of replaying a recording")
    p.add_argument("--record", action="store_true",
                   help="with --live: record the estimates to OUT/estimate.mcap")
    p.add_argument("--seconds", type=float,
                   help="with --live: stop after this long (default: at Ctrl-C or SIGTERM)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="serve the running estimate live to Foxglove on ws://127.0.0.1:PORT "
                        "(default port 8765; docs/foxglove_layout.json lays out the panels)")
    p.add_argument("--size", default="1280x480",
                   help="estimate.mp4's size, WIDTHxHEIGHT: two panels side by side "
                        "(default 1280x480)")
    p.add_argument("--objects", help="object catalog (YAML, e.g. config/objects.yaml) for a "
                                     "recording without /take/info, as a live system has")
    p.add_argument("--namespace",
                   help="run every node in this ROS namespace (e.g. /wearer1; default: none)")
    p.add_argument("--domain", type=int,
                   help="ROS_DOMAIN_ID of the graph (default: a private one per run); graphs "
                        "in different namespaces may share one")
    p.add_argument("--record-features", action="store_true",
                   help="also record the intermediate features /ego/flow and "
                        "/ego/kinematic/context (most of the recording's bytes)")
    p.set_defaults(func=v._run)

    p = verbs.add_parser(
        "bench", help="measure physics, each stage, the whole graph and training speed",
        description="Physics steps/s beside gymnasium's Humanoid-v5, each stage per frame "
                    "(median, p95), the graph's real-time factor and latency, and training "
                    "samples/s, measured on this machine in one run (docs/PERFORMANCE.md).")
    p.add_argument("--policy", help="policy checkpoint (default: the shipped one)")
    p.add_argument("--no-graph", action="store_true", help="skip the two `ego_pose run`s")
    p.add_argument("--no-training", action="store_true", help="skip the training speeds")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._bench)

    p = verbs.add_parser(
        "bench-scaling", help="PPO samples/s on Ray against the process pool, and a projection",
        description="PPO on the sample takes with the shipped policy's settings: the process "
                    "pool and a local Ray with 1 and 2 workers, Ray's overhead, and the "
                    "samples/s a larger node would give (docs/SCALING.md).")
    p.add_argument("--iterations", type=int, default=5, help="per run (default 5)")
    p.add_argument("--samples-per-iter", type=int, default=8192, help="default 8192")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=v._bench_scaling)

    vp.add_parsers(verbs)
    return parser


def main(argv: list[str] | None = None) -> int:
    # Off-screen rendering needs EGL; it must be chosen before mujoco is first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
