"""`imureach rendezvous` (the success-rate study) and `imureach robot` (the live planner)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from imureach.errors import InputError
from imureach.stream.wire import DEFAULT_ADDRESS


def add_commands(commands) -> None:
    _add_rendezvous(commands)
    _add_robot(commands)


def _planner_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speed-scale", type=float, default=0.5,
                   help="fraction of the Panda's velocity/acceleration/jerk limits (default 0.5)")
    p.add_argument("--handover-offset", type=float, default=0.02,
                   help="meet the hand this far in front of the wrist, towards the palm, m (default 0.02)")


def _commit_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--commit-p", type=float, default=0.8,
                   help="with a model that gives a distribution over the cells: commit to a cell this probable "
                        "(default 0.8); below it drive to the point of least expected distance")
    p.add_argument("--release-p", type=float, default=0.5,
                   help="a committed cell less probable than this is let go (default 0.5)")
    # imureach.robot.commit.STOPPED_HAND, written out: parsing the command line loads no numpy
    p.add_argument("--stopped-hand", default="distribution", choices=("distribution", "always", "off"),
                   help="once the stream says the motion is over (flag stopped), drive to the mean of the wrist "
                        "estimates since: for a prediction with a distribution over the cells (default), for any "
                        "(always), or never (off)")


def _commit_config(args: argparse.Namespace):
    from imureach.robot.commit import CommitConfig

    return CommitConfig(commit_p=args.commit_p, release_p=args.release_p, stopped_hand=args.stopped_hand)


def _shoulder(args: argparse.Namespace) -> str:
    return "known" if args.shoulder_known else "tracked" if args.shoulder_tracked else "estimate"


def _planner_config(args: argparse.Namespace):
    from imureach.robot.planner import PlannerConfig

    return PlannerConfig(speed_scale=args.speed_scale, handover_offset_m=args.handover_offset)


def _add_rendezvous(commands) -> None:
    p = commands.add_parser("rendezvous", help="success-rate study: the Panda meets the hand, predictive vs reactive")
    p.add_argument("--model", type=Path, help="target checkpoint (default: the demo's, or quick models trained now)")
    p.add_argument("--reaches", type=int, default=15, help="reaches per participant (default 15, the paper's)")
    p.add_argument("--participants", default="p1,p2,p3", help="of p1 (trained), p2, p3 (unseen); default all")
    p.add_argument("--out", type=Path, default=Path("rendezvous"), help="folder for results.json and figures")
    p.add_argument("--window", type=float, default=1.0, help="success window after the motion ends, s (default 1)")
    p.add_argument("--runtime", default="torch", choices=("torch", "onnx"))
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--wrist-kind", default="armvec", choices=("armvec", "wrist"),
                   help="without --model: LSTM-Pos on the armvec wrist model (default, the best here) or on the "
                        "paper's MLP")
    shoulder = p.add_mutually_exclusive_group()
    shoulder.add_argument("--shoulder-known", action="store_true",
                          help="give an armvec wrist model each reach's true shoulder at its start (from motion "
                               "capture), standing in for a calibration (default: the model's own estimate)")
    shoulder.add_argument("--shoulder-tracked", action="store_true",
                          help="give an armvec wrist model the true shoulder at every sample (the trunk's lean too): "
                               "a perfect shoulder tracker's bound")
    p.add_argument("--session", default="handover", choices=("handover", "shuffled"),
                   help="each participant's reaches as one session in order, a stance kept for a block of reaches "
                        "(default), or picked at random from three donnings, a new stance every reach")
    p.add_argument("--touches", type=int, default=0,
                   help="calibrate each participant with this many touches before their session (default 0)")
    p.add_argument("--correction", choices=("offset", "shoulder"),
                   help="where the touches' correction lives (default offset; shoulder: armvec models)")
    p.add_argument("--self-calibrate", action="store_true",
                   help="learn each participant's correction from every hand-over during their session")
    p.add_argument("--fit-body", action="store_true",
                   help="without --measured-body, the touches measure each participant's body (arm scale, height in "
                        "the training body's proportions) instead of giving their mean offset")
    p.add_argument("--measured-body", action="store_true",
                   help="each participant's measures correct an armvec model: the arm vector scaled to their arm, "
                        "the shoulder moved to their height")
    p.add_argument("--profile", type=Path, action="append", metavar="FILE",
                   help="a participant's profile from `imureach calibrate` (repeat for several): their session "
                        "starts with it instead of touches")
    p.add_argument("--torso", action="store_true",
                   help="the participants wear the third band, on the sternum (for a wrist model that reads it: "
                        "`train wrist --kind armvec --torso-inputs`); the same reaches otherwise")
    p.add_argument("--no-trunk-lean", action="store_true",
                   help="keep a given shoulder (calibration, hand-overs, --shoulder-known) where it was at the "
                        "reach's start, not moved with the trunk's lean (a torso model's estimate; two bands: "
                        "the board's once the hand has stopped)")
    p.add_argument("--hold-shoulder", action="store_true",
                   help="without a given shoulder, hold the armvec model's own estimate through each reach at its "
                        "mean over the rest before it, moved with the trunk's lean as a given one is")
    _planner_options(p)
    _commit_options(p)
    from imureach.cli.view import add_rerun_option

    add_rerun_option(p)
    p.set_defaults(run=_run_rendezvous)


def _run_rendezvous(args: argparse.Namespace) -> int:
    from imureach.cli.view import rerun_study_view
    from imureach.models.checkpoint import load_checkpoint
    from imureach.outputs import RENDEZVOUS, check_into
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig
    from imureach.train.default_models import default_model

    check_into(args.out, RENDEZVOUS, command="rendezvous")  # never into a dataset, a checkpoint or a report
    config = StudyConfig(reaches=args.reaches, participants=tuple(args.participants.split(",")), seed=args.seed,
                         window_s=args.window, runtime=args.runtime, planner=_planner_config(args),
                         shoulder=_shoulder(args), session=args.session,
                         touches=args.touches, correction=args.correction, self_calibrate=args.self_calibrate,
                         measured_body=args.measured_body, fit_body=args.fit_body, commit=_commit_config(args),
                         torso=args.torso,
                         trunk_lean=not args.no_trunk_lean, hold_shoulder=args.hold_shoulder)
    profiles = _profiles(args.profile or [])
    view = rerun_study_view(args.rerun)  # None without --rerun; a bad path is refused before any model is trained
    try:
        if args.model is None:
            model, note = default_model(args.out, wrist_kind=args.wrist_kind)
        else:
            model, note = args.model, str(args.model)
        print(f"model: {note}", flush=True)
        result = run_study(load_checkpoint(model), config, args.out, note, profiles=profiles, view=view)
    finally:
        if view is not None:
            view.close()
    print("\n".join(result.table))
    print("wrote " + ", ".join(str(f) for f in result.files))
    return 0


def _profiles(paths: list[Path]) -> dict:
    """Participant -> profile, one each."""
    from imureach.calibration.profile import read_profile

    profiles = {}
    for path in paths:
        profile = read_profile(path)
        if profile.participant in profiles:
            raise InputError(f"--profile {path}: a second profile of {profile.participant}; give one per participant")
        profiles[profile.participant] = profile
    return profiles


def _add_robot(commands) -> None:
    p = commands.add_parser("robot", help="the rendezvous planner as its own process on the prediction stream")
    p.add_argument("--sub", default=DEFAULT_ADDRESS, help=f"prediction stream (default {DEFAULT_ADDRESS})")
    p.add_argument("--log", type=Path, help="append the robot's state here each cycle (JSON lines)")
    p.add_argument("--pub", help="also publish the state on this ZeroMQ address (topic imureach.robot)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--contact-after", type=float, metavar="SECONDS",
                   help="with --pub: publish a hand-over contact (topic imureach.contact, for `stream --learn-from`) "
                        "once the hand has held still at the rendezvous point this long (default: none)")
    p.add_argument("--franka", metavar="HOST",
                   help="drive a real Franka arm at this FCI address through franky-control instead of the kinematic "
                        "model (pip install -e '.[franka]'; franky-sim serves on 127.0.0.1)")
    p.add_argument("--no-realtime", action="store_true",
                   help="with --franka: run without a real-time kernel (franky-sim; libfranka refuses otherwise)")
    _planner_options(p)
    _commit_options(p)
    from imureach.stream.threads import add_threads_option

    add_threads_option(p)
    from imureach.cli.view import add_rerun_option

    add_rerun_option(p)
    p.set_defaults(run=_run_robot)


def _run_robot(args: argparse.Namespace) -> int:
    from imureach.stream.threads import pin_threads

    pin_threads(args.threads)  # first: NumPy's and PyTorch's pools start at this size when they load
    from threading import Event

    from imureach.cli.view import rerun_view
    from imureach.robot.live import LiveConfig, LiveRobot

    if args.no_realtime and args.franka is None:
        raise InputError("--no-realtime is for --franka HOST (the kinematic model needs no real-time kernel)")
    if args.contact_after is not None and (args.pub is None or not args.contact_after > 0):
        raise InputError("--contact-after needs --pub (the contacts go out on it) and a positive number of seconds")
    stop = Event()
    planner = _arm(args)
    view = rerun_view(args.rerun, panda=planner.panda)  # None without --rerun
    live = LiveConfig(sub=args.sub, log=args.log, pub=args.pub, duration_s=args.duration,
                      contact_after_s=args.contact_after, commit=_commit_config(args))
    robot = LiveRobot(planner, live, stop, view=view)
    # Ctrl-C as SIGTERM: the loop ends after a whole cycle and run() sets the counters it reports
    for stopping in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stopping, lambda *_: stop.set())
    arm = f", Franka arm at {args.franka}" if args.franka else ""
    print(f"robot planner on {args.sub}{arm}, speed scale {args.speed_scale:g}; Ctrl-C stops", file=sys.stderr,
          flush=True)
    try:
        counters = robot.run()
    finally:
        robot.close()
        if args.franka:
            planner.close()  # stops the arm
        if view is not None:
            view.close()
    shown = ", ".join(f"{k} {v}" for k, v in sorted(counters.items()) if v)
    print(f"robot stopped: {shown or 'nothing received'}", file=sys.stderr, flush=True)
    return 0


def _arm(args: argparse.Namespace):
    """The kinematic planner (the default) or, with --franka, the real arm behind the same interface."""
    from imureach.robot.panda import Panda

    if args.franka is None:
        from imureach.robot.planner import RendezvousPlanner

        return RendezvousPlanner(Panda(), _planner_config(args))
    from imureach.robot.franka import FrankaArm, FrankaConfig

    return FrankaArm(FrankaConfig(args.franka, _planner_config(args), realtime=not args.no_realtime), Panda())
