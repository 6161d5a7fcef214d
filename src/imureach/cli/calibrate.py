"""`imureach calibrate`: a participant profile from a minute of touches (docs/calibration.md)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from imureach.errors import InputError


def add_commands(commands) -> None:
    p = commands.add_parser("calibrate", help="a new person in one minute: touch K prompted cells, get a profile "
                                              "that stream, robot, rendezvous and demo load (--profile)")
    p.add_argument("--model", type=Path, required=True, help="the checkpoint the profile is for (LSTM-Pos or wrist)")
    p.add_argument("--participant", required=True, help="whose profile (refused later for anyone else)")
    p.add_argument("--out", type=Path, required=True, help="the profile, a JSON file (replaced atomically)")
    p.add_argument("--source",
                   help="serial:PORT, the band (a guided session), or replay:DATASET (the participant's first "
                        "episodes stand for the touches)")
    p.add_argument("--touches", type=int, default=5,
                   help="cells to touch (default 5); 0 writes the profile of --body alone (none without it), "
                        "for hand-overs to refine (`stream --learn-from`)")
    p.add_argument("--cells", help="touch these cells, e.g. D2,A0,G5 (default: --touches cells spread over the board)")
    p.add_argument("--correction", choices=("offset", "shoulder"),
                   help="an offset on the model's estimates (default), or the shoulder's place (armvec models)")
    p.add_argument("--body", help="HEIGHT,UPPER_ARM,FOREARM in m: an armvec model's arm vector is scaled to this "
                                  "arm and its shoulder moved to this height; a body-input model reads it")
    p.add_argument("--fit-body", action="store_true",
                   help="without --body, an armvec model's touches measure the person's body (their arm's length; "
                        "height in the training body's proportions) instead of giving their mean offset")
    p.add_argument("--hand-depth", type=float, default=0.045,
                   help="the wrist in front of the touched board point, m (default 0.045)")
    p.add_argument("--recording", type=Path,
                   help="where the touches are recorded (default: beside --out, NAME-touches)")
    p.add_argument("--protocol", default="framed", choices=("legacy", "framed"), help="serial protocol")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("--rate", type=float, default=60.0, help="the band's sample rate, Hz (default 60)")
    p.add_argument("--legacy-units", default="deg/s,g,mG", help="units of a legacy stream (default deg/s,g,mG)")
    p.add_argument("--countdown", type=float, default=1.0, help="seconds from prompt to 'go' (default 1)")
    p.add_argument("--timeout", type=float, default=15.0, help="prompt again after this many seconds (default 15)")
    p.set_defaults(run=_run_calibrate)


def _run_calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from imureach.calibration.apply import arm_scale_for, fit_profile, height_shift_for, training_body_of
    from imureach.calibration.fit import GATE_M
    from imureach.calibration.profile import wrist_of, write_profile
    from imureach.models.body import parse_body, reference_body
    from imureach.models.checkpoint import load_checkpoint
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor

    if args.out.exists() and not args.out.is_file():
        raise InputError(f"--out {args.out} is a folder; give a file name for the profile, e.g. {args.out}/p2.json")
    if args.out.suffix != ".json":
        raise InputError(f"--out {args.out}: a profile is a JSON file; give it a .json name")
    if not 0.0 <= args.hand_depth <= 0.15:
        raise InputError(f"--hand-depth {args.hand_depth:g} m is not a hand's depth; use 0 to 0.15 (default 0.045)")
    checkpoint = load_checkpoint(args.model)
    body = None if args.body is None else parse_body(args.body)
    reads_body = reference_body(wrist_of(checkpoint).model) is not None  # a body-input model reads it itself
    given = None if body is None or not reads_body else tuple(float(v) for v in body)
    predictor = StreamingPredictor(checkpoint, PredictorConfig(onset="none", body_m=given))
    if body is not None and not reads_body and arm_scale_for(checkpoint, body) == 1.0 and not np.any(
            height_shift_for(checkpoint, body)):
        print("note: this model cannot use the measures (it reads no body and records no training body: trained "
              "before imureach recorded it, or not an armvec model); they are kept in the profile, not applied")
    if args.touches == 0 and args.cells is None:
        return _empty_profile(args, checkpoint, body)
    if args.source is None:
        raise InputError("--source is needed for touches: serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET")
    cells = _cells(args, predictor.board)
    touches = _touches(args, cells, predictor.board, body)
    profile = fit_profile(predictor, checkpoint, args.participant, [(t.cell, t.imu, t.torso) for t in touches],
                          predictor.sample_rate_hz, predictor.board, args.hand_depth, body, space=args.correction,
                          fit_body=args.fit_body)
    write_profile(profile, args.out)
    if args.fit_body and body is None and profile.body_source is None and training_body_of(wrist_of(checkpoint)):
        print("note: this model records no usable touch slope (metrics.touch_slope missing, from before imureach "
              "recorded it, or outside 0.5-2, a model trained too briefly): the touches give the person's correction, "
              "not their body")
    for touch in profile.touches:
        print(f"  {touch.cell}: implies {_mm(touch.implied_m)}{'' if touch.used else '  (left out: an outlier)'}")
    used = sum(t.used for t in profile.touches)
    if not used:
        print(f"note: no two touches agree within {GATE_M * 1000:.0f} mm (a wrong cell, or a reach that never got "
              "there): no correction from them; touch the cells again")
    if profile.body_source == "touches":
        print(f"  their body from the touches: arm scale {profile.arm_scale:.3f} (their arm over the model's training "
              f"arm), about {profile.body_m[0]:.2f} m tall by where the touches put the shoulder")
    if profile.touched_m is not None:
        print(f"  the stance of the touches: {_mm(profile.touched_m)}; the person in every stance is the prior moved "
              "towards it as far as one stance tells (docs/calibration.md)")
    value = "none" if profile.value_m is None else _mm(profile.value_m)
    print(f"{args.participant}'s {profile.space} correction {value} from {used} of "
          f"{len(profile.touches)} touches -> {args.out} (use it with --profile {args.out})")
    return 0


def _empty_profile(args: argparse.Namespace, checkpoint, body) -> int:
    """No touches: the profile of the measures alone (none without --body), for hand-overs to fill."""
    import dataclasses

    from imureach.calibration.apply import profile_from_body
    from imureach.calibration.profile import write_profile

    profile = dataclasses.replace(profile_from_body(checkpoint, args.participant, body, args.correction),
                                  hand_depth_m=args.hand_depth)
    write_profile(profile, args.out)
    value = "none" if profile.value_m is None else _mm(profile.value_m)
    print(f"{args.participant}'s profile from no touches: correction {value}, arm scale {profile.arm_scale:.3f} -> "
          f"{args.out} (hand-overs refine it: imureach stream --profile {args.out} --learn-from ADDRESS)")
    return 0


def _mm(values) -> str:
    return "(" + ", ".join(f"{1000 * v:+.0f}" for v in values) + ") mm"


def _cells(args: argparse.Namespace, board) -> list[str]:
    from imureach.record.calibrate import spread_cells

    if args.cells is None:
        return spread_cells(board, args.touches)
    cells = [c.strip() for c in args.cells.split(",") if c.strip()]
    for cell in cells:
        board.cell_index(cell)  # a cell off the board: a clear error naming the board's cells
    return cells


def _touches(args: argparse.Namespace, cells: list[str], board, body):
    from imureach.record.calibrate import touches_from_dataset, touches_from_recording

    kind, _, where = args.source.partition(":")
    if kind == "replay" and where:
        return touches_from_dataset(Path(where), args.participant, len(cells),
                                    cells if args.cells is not None else None)
    if kind != "serial" or not where:
        raise InputError(f"--source {args.source!r}: use serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET")
    return touches_from_recording(_record_touches(args, cells, board, body))


def _record_touches(args: argparse.Namespace, cells: list[str], board, body):
    """``body``: the parsed --body (height, upper arm, forearm, m), or None: the recording's default person."""
    from threading import Event

    from imureach.cli.record import _from_first_sample, _with_bands_of
    from imureach.data.meta import Participant, check_sample_rate
    from imureach.outputs import RECORDING, check_into
    from imureach.record.calibrate import touch_prompts
    from imureach.record.recording import EpisodeWindow, RecordingHeader, RecordingWriter, read_recording
    from imureach.record.session import GuidedSession, SessionConfig
    from imureach.stream.sources import SerialConfig, decoder_options, make_source

    folder = args.recording or args.out.with_name(args.out.stem + "-touches")
    check_into(folder, RECORDING, option="--recording", command="calibrate")
    check_sample_rate(args.rate, "--rate")
    prompts = touch_prompts(cells)
    height, upper_arm, forearm = (1.75, 0.29, 0.285) if body is None else (float(v) for v in body)
    person = Participant(args.participant, upper_arm_m=upper_arm, forearm_m=forearm, height_m=height)
    header = RecordingHeader(participant=person, protocol=args.protocol,
                             sample_rate_hz=args.rate, plan=tuple(prompts), board=board,
                             window=EpisodeWindow(length=round(2.0 * args.rate)), split="test",
                             created_unix_s=time.time())
    stop = Event()
    serial = SerialConfig(port="", protocol=args.protocol, baud=args.baud, sample_rate_hz=args.rate,
                          decoder_options=decoder_options(args.protocol, args.legacy_units))
    source = make_source(args.source, stop, serial=serial, kinds=("serial",))
    try:
        first = _from_first_sample(source, args.source)
        if first is None:
            raise InputError(f"no sample came from {args.source}: check the port, the cable and --protocol")
        sample, samples = first
        header = _with_bands_of(header, sample, resume=False)  # a three-band set's torso is recorded too
        print("stand where you will work, arm relaxed at your side; at each 'go', touch the cell with your palm "
              "and hold it there until the next prompt", flush=True)
        writer = RecordingWriter(folder, header)
        writer.log("started", prompts_left=len(prompts))
        summary = GuidedSession(writer, prompts, SessionConfig(countdown_s=args.countdown,
                                                               prompt_timeout_s=args.timeout,
                                                               wait_for_enter=False)).run(samples)
    finally:
        source.close()
    if summary.interrupted or summary.remaining:
        raise InputError(f"calibration stopped with {summary.remaining} of {len(prompts)} touches left (kept in "
                         f"{folder}); run it again")
    return read_recording(folder)
