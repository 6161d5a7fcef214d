"""`imureach export`, `device simulate`, `stream`, `listen`: the real-time path, process by process."""

from __future__ import annotations

import argparse
import signal
import sys
import tempfile
import time
from pathlib import Path

from imureach.errors import InputError
from imureach.stream.wire import DEFAULT_ADDRESS

DEFAULT_LINK = Path(tempfile.gettempdir()) / "imureach-device"


def add_commands(commands) -> None:
    _add_export(commands)
    _add_device(commands)
    _add_stream(commands)
    _add_listen(commands)


def _add_export(commands) -> None:
    p = commands.add_parser("export", help="write ONNX files beside a checkpoint, for --runtime onnx")
    p.add_argument("model", type=Path, help="checkpoint folder")
    p.set_defaults(run=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    from imureach.models.checkpoint import load_checkpoint
    from imureach.models.export import TOLERANCE_M, export_onnx

    files = export_onnx(load_checkpoint(args.model))
    print(f"wrote {', '.join(str(f) for f in files)} (checked against PyTorch within {TOLERANCE_M * 1000:g} mm)")
    return 0


def _add_device(commands) -> None:
    device = commands.add_parser("device", help="the wearable device").add_subparsers(title="device commands",
                                                                                      metavar="COMMAND")
    p = device.add_parser("simulate", help="stream simulated reaches through a pseudo-terminal at 60 Hz")
    p.add_argument("--protocol", default="legacy", choices=("legacy", "framed"))
    p.add_argument("--link", type=Path, default=DEFAULT_LINK, help=f"stable path to the port (default {DEFAULT_LINK})")
    p.add_argument("--reaches", type=int, help="stop after this many reaches (default: until Ctrl-C)")
    p.add_argument("--rest", type=float, default=1.0, help="seconds of rest before each reach (default 1)")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--truth", type=Path, help="append each reach's true target here (JSON lines)")
    p.add_argument("--plan", type=Path, help="reach the cells of this plan in order (`imureach record --write-plan`)")
    p.add_argument("--mocap", type=Path, help="on exit, write what a motion-capture system saw to this CSV file")
    p.add_argument("--mocap-format", default="motive", choices=("motive", "generic"))
    p.add_argument("--torso", action="store_true", help="a third band, on the sternum: three-band frames "
                                                        "(needs --protocol framed)")
    p.set_defaults(run=_run_device_simulate)


def _run_device_simulate(args: argparse.Namespace) -> int:
    from imureach.record.plan import read_plan
    from imureach.sim.band import DeviceConfig, SimulatedDevice
    from imureach.sim.mocap import MocapExportConfig

    plan = tuple(p.cell for p in read_plan(args.plan)) if args.plan else None
    mocap = MocapExportConfig(path=args.mocap, format=args.mocap_format) if args.mocap else None
    reaches = args.reaches if args.reaches is not None or plan is None else len(plan)
    device = SimulatedDevice(DeviceConfig(protocol=args.protocol, reaches=reaches, rest_s=args.rest, seed=args.seed,
                                          plan=plan, mocap=mocap, torso=args.torso), link=args.link, truth=args.truth)
    port = device.plug()
    signal.signal(signal.SIGTERM, lambda *_: device.stop.set())
    bands = " with the torso band" if args.torso else ""
    print(f"simulated device on {port} (also {args.link}): protocol {args.protocol}{bands}, 60 Hz, from when a reader "
          "opens it; Ctrl-C stops", flush=True)

    def announce(reach: dict) -> None:
        x, y, z = reach["target_m"]
        print(f"reach {reach['reach']}: target {reach['target_cell']} ({x:+.3f}, {y:+.3f}, {z:+.3f}) m", flush=True)

    try:
        device.run(on_reach=announce)
    except KeyboardInterrupt:
        pass
    finally:
        device.close()
        print(f"sent {device.counters['samples_sent']} samples", flush=True)
    return 0


def _add_stream(commands) -> None:
    p = commands.add_parser("stream", help="device or recording -> streaming predictor -> ZeroMQ / JSON lines / LSL")
    p.add_argument("--source", required=True, help="serial:PORT (a device) or replay:DATASET (its test episodes)")
    p.add_argument("--protocol", default="legacy", choices=("legacy", "framed"),
                   help="serial protocol (default legacy)")
    p.add_argument("--baud", type=int, default=57600)
    p.add_argument("--legacy-units", default="deg/s,g,mG",
                   help="units of the legacy stream's gyro, accel, mag values (default deg/s,g,mG)")
    p.add_argument("--model", type=Path, required=True, help="target (or wrist) checkpoint folder")
    p.add_argument("--runtime", default="torch", choices=("torch", "onnx"), help="onnx needs `imureach export` first")
    p.add_argument("--sink", action="append", help=f"zmq[:ADDRESS] (default {DEFAULT_ADDRESS}), "
                                                   "zmq+msgpack[:ADDRESS], jsonl[:FILE], lsl, "
                                                   "mcap:FILE.mcap (ROS 2 messages, docs/ros.md); repeat for several "
                                                   "(default zmq)")
    p.add_argument("--onset", default="detect", choices=("detect", "none"),
                   help="start each reach at motion onset (default) or at the stream's start")
    p.add_argument("--realtime", action="store_true",
                   help="replay at the recording's rate (default: as fast as possible)")
    p.add_argument("--poll", default="block", choices=("block", "spin"),
                   help="serial reads: block (default) or spin, which spends a core to cut latency by a third")
    p.add_argument("--cpu", type=int, help="run the loop on this CPU only")
    p.add_argument("--count", type=int, help="stop after this many samples")
    p.add_argument("--give-up-after", type=float, metavar="SECONDS",
                   help="stop with an error after this long without samples (default: wait until stopped)")
    p.add_argument("--shoulder", metavar="X,Y,Z", help="the shoulder's place, m, board frame, for an armvec "
                   "wrist model (default: the model's own estimate)")
    p.add_argument("--no-trunk-lean", action="store_true",
                   help="keep a given shoulder (--shoulder, a profile, hand-overs) where it is through a reach, not "
                        "moved with the trunk's lean (a torso model's estimate; two bands: the board's once the "
                        "hand has stopped)")
    p.add_argument("--hold-shoulder", action="store_true",
                   help="without a given shoulder, hold the armvec model's own estimate through each reach at its "
                        "mean over the rest before it, moved with the trunk's lean as a given one is")
    _body_options(p)
    p.add_argument("--profile", type=Path, metavar="FILE", help="the participant's profile from `imureach calibrate` "
                   "(their correction to this model; refused for another model or, with --participant, person)")
    p.add_argument("--learn-from", metavar="ADDRESS", help="with --profile: correct it from the hand-overs the robot "
                   "publishes there (`imureach robot --pub ADDRESS --contact-after S`), saving it after each")
    _threads_option(p)
    from imureach.cli.view import add_rerun_option

    add_rerun_option(p)
    p.set_defaults(run=_run_stream)


def _body_options(p) -> None:
    body = p.add_mutually_exclusive_group()
    body.add_argument("--body", metavar="H,U,F", help="the participant's height, upper arm and forearm, m "
                      "(e.g. 1.75,0.29,0.285), for a wrist model with body inputs (default: its training mean)")
    body.add_argument("--participant", type=Path, metavar="FILE",
                      help='the participant as JSON, e.g. {"name": "p2", "height_m": 1.88, "upper_arm_m": 0.335, '
                           '"forearm_m": 0.303}: the same as --body')


def _body(args: argparse.Namespace) -> tuple[float, float, float] | None:
    from imureach.models.body import body_of, parse_body, read_participant

    if args.participant is not None:
        return tuple(float(v) for v in body_of(read_participant(args.participant)))
    return None if args.body is None else tuple(float(v) for v in parse_body(args.body))


def _stream_body(args: argparse.Namespace, checkpoint) -> tuple[float, float, float] | None:
    """The body the model reads; with --profile, --participant also names the person, so a model
    without body inputs takes its name alone."""
    from imureach.models.body import reference_body
    from imureach.models.registry import WRIST

    body = _body(args)
    wrist = checkpoint if checkpoint.family == WRIST else checkpoint.wrist
    takes_body = wrist is not None and reference_body(wrist.model) is not None
    if args.profile is not None and args.participant is not None and not takes_body:
        return None
    return body


def _shoulder(text: str | None) -> tuple[float, float, float] | None:
    """``--shoulder X,Y,Z`` in m: three finite numbers, or an InputError with an example."""
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(abs(v) < float("inf") for v in values):
        raise InputError(f"--shoulder {text}: expected three coordinates in m, x,y,z in the board frame, "
                         "e.g. 0.1,-0.45,0.35")
    return values


def _apply_profile(args: argparse.Namespace, predictor, checkpoint) -> None:
    from imureach.calibration.apply import apply_profile
    from imureach.calibration.profile import read_profile
    from imureach.models.body import read_participant

    if args.shoulder is not None:
        raise InputError("--shoulder and --profile both place the shoulder: give one of them")
    profile = read_profile(args.profile)
    person = read_participant(args.participant).name if args.participant is not None else None
    apply_profile(predictor, profile, checkpoint, person, where=str(args.profile))
    if profile.body_m is not None and predictor.body_m is not None and args.body is None and person is None:
        import numpy as np

        predictor.body_m = np.asarray(profile.body_m, dtype=np.float32)
    value = "none yet" if profile.value_m is None else ", ".join(f"{1000 * v:+.0f}" for v in profile.value_m) + " mm"
    print(f"{profile.participant}'s profile: {profile.space} correction {value} ({len(profile.touches)} touches, "
          f"{profile.contacts} hand-overs)", file=sys.stderr, flush=True)
    return profile


def _learner(args: argparse.Namespace, predictor, checkpoint, profile):
    if args.learn_from is None:
        return None
    from imureach.calibration.learn import ContactLearner

    print(f"learning from the hand-overs on {args.learn_from}, saving to {args.profile}", file=sys.stderr, flush=True)
    return ContactLearner(args.learn_from, predictor, checkpoint, profile, args.profile)


def _watchers(view, learner, predictor):
    """The pipeline's per-message hook: the rerun view, then the hand-overs since the last sample."""
    if view is None and learner is None:
        return None

    def watch(message: dict, truth: dict) -> None:
        if view is not None:
            view.log_stream(message, truth)
        if learner is not None:
            learner.poll(predictor.last_values)

    return watch


def _source(args: argparse.Namespace, stop):
    from imureach.stream.sources import ReplayConfig, SerialConfig, decoder_options, make_source

    serial = SerialConfig(port="", protocol=args.protocol, baud=args.baud, poll=args.poll,
                          decoder_options=decoder_options(args.protocol, args.legacy_units))
    replay = ReplayConfig(dataset=Path(), realtime=args.realtime)
    return make_source(args.source, stop, serial=serial, replay=replay)


def _threads_option(p) -> None:
    from imureach.stream.threads import add_threads_option

    add_threads_option(p)


def _run_stream(args: argparse.Namespace) -> int:
    from imureach.stream.threads import pin_threads

    pin_threads(args.threads)  # first: NumPy's and PyTorch's pools start at this size when they load
    from threading import Event

    from imureach.cli.view import rerun_view
    from imureach.models.checkpoint import load_checkpoint
    from imureach.stream.pipeline import Pipeline, PipelineConfig
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor
    from imureach.stream.scheduling import pin
    from imureach.stream.sinks import make_sink

    pin(args.cpu)
    give_up = _give_up_after(args)
    stop = Event()
    checkpoint = load_checkpoint(args.model)
    config = PredictorConfig(runtime=args.runtime, onset=args.onset, onnx_threads=args.threads,
                             shoulder_m=_shoulder(args.shoulder), body_m=_stream_body(args, checkpoint),
                             trunk_lean=not args.no_trunk_lean, hold_shoulder=args.hold_shoulder)
    predictor = StreamingPredictor(checkpoint, config)
    if args.learn_from is not None and args.profile is None:
        raise InputError("--learn-from needs --profile FILE, the profile it corrects (`imureach calibrate --touches 0` "
                         "writes an empty one)")
    profile = _apply_profile(args, predictor, checkpoint) if args.profile is not None else None
    learner = _learner(args, predictor, checkpoint, profile)
    view = rerun_view(args.rerun, board=predictor.board, shoulder_m=config.shoulder_m)  # None without --rerun
    source = _source(args, stop)
    sinks = [make_sink(spec, predictor.board) for spec in (args.sink or ["zmq"])]
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    where = ", ".join(getattr(s, "address", type(s).__name__) for s in sinks)
    print(f"streaming {source.description} through {args.model} ({args.runtime}) to {where}; Ctrl-C stops",
          file=sys.stderr, flush=True)
    if predictor.shoulder_m is not None:
        place = ", ".join(f"{v:.3f}" for v in predictor.shoulder_m)
        own = "shoulder: the model's own estimate" + (", held through each reach" if args.hold_shoulder else "")
        print(f"shoulder at {place} m (given)" if args.shoulder else own,
              file=sys.stderr, flush=True)
    if predictor.body_m is not None:
        measures = ", ".join(f"{v:.3f}" for v in predictor.body_m)
        where = "given" if args.body or args.participant else "the model's training mean; give yours with --body"
        print(f"body (height, upper arm, forearm) {measures} m ({where})", file=sys.stderr, flush=True)
    pipeline = Pipeline(source, predictor, sinks, PipelineConfig(max_samples=args.count,
                                                                 give_up_after_s=give_up),
                        on_message=_watchers(view, learner, predictor),
                        tell=lambda line: print(f"imureach stream: {line}", file=sys.stderr, flush=True))
    started = time.perf_counter()
    try:
        pipeline.run()
    except KeyboardInterrupt:
        pass
    finally:
        source.close()
        counters = pipeline.all_counters()
        for sink in sinks:
            sink.close()
        if view is not None:
            view.close()
        if learner is not None:
            learner.close()
            counters.update(learner.counters)
    elapsed = time.perf_counter() - started
    shown = ", ".join(f"{k} {v}" for k, v in sorted(counters.items()) if v)
    print(f"stream ended after {elapsed:.1f} s: {shown or 'nothing received'}", file=sys.stderr, flush=True)
    return 0


def _give_up_after(args: argparse.Namespace) -> float | None:
    seconds = args.give_up_after
    if seconds is not None and not 0 < seconds < float("inf"):
        raise InputError(f"--give-up-after {seconds:g}: expected a positive number of seconds, e.g. 30")
    return seconds


def _add_listen(commands) -> None:
    p = commands.add_parser("listen", help="print the predictions published by `imureach stream`")
    p.add_argument("--sub", default=DEFAULT_ADDRESS,
                   help=f"address to subscribe to (default {DEFAULT_ADDRESS})")
    p.add_argument("--every", type=int, default=6, help="print every n-th prediction of a reach (default 6: 10 Hz)")
    p.add_argument("--count", type=int, help="stop after this many predictions")
    p.add_argument("--truth", type=Path, help="truth file of `imureach device simulate --truth`: print the error too")
    p.add_argument("--json", action="store_true", help="print the raw messages")
    p.set_defaults(run=_run_listen)


def _run_listen(args: argparse.Namespace) -> int:
    from imureach.stream.listen import Listener, json_line

    listener = Listener(args.sub, truth=args.truth)
    print(f"listening on {args.sub}; Ctrl-C stops", file=sys.stderr, flush=True)
    received = 0  # predictions: the stream's status messages are shown, not counted
    try:
        for message in listener.messages():
            received += "topic" not in message
            line = json_line(message) if args.json else listener.describe(message, args.every)
            if line:
                print(line, flush=True)
            if args.count is not None and received >= args.count:
                break
    except KeyboardInterrupt:
        pass
    finally:
        listener.close()
    skipped = listener.undecodable + listener.targets_ignored
    print(f"listen stopped: {received} predictions" + (f", skipped {listener.undecodable} undecodable, "
          f"{listener.targets_ignored} targets unreadable" if skipped else ""), file=sys.stderr, flush=True)
    return 0
