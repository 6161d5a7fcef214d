"""`imureach record` and `imureach import mocap`: labelled episodes from the real band."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from imureach.errors import InputError


def add_commands(commands) -> None:
    p = commands.add_parser("record", help="a guided recording session with the band (and its motion capture)")
    p.add_argument("--source", help="serial:PORT, the band (e.g. serial:/dev/ttyACM0)")
    p.add_argument("--protocol", default="framed", choices=("legacy", "framed"),
                   help="serial protocol (default framed)")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("--rate", type=float, default=60.0, help="the band's sample rate, Hz (default 60)")
    p.add_argument("--legacy-units", default="deg/s,g,mG", help="units of a legacy stream (default deg/s,g,mG)")
    p.add_argument("--out", type=Path, required=True, help="recording folder (created; --resume to continue one)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted session where it stopped")
    _participant_options(p)
    p.add_argument("--repeats", type=int, default=2, help="reaches to each cell per block (default 2)")
    p.add_argument("--blocks", type=int, default=1, help="blocks, with the bands re-donned between them (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the prompts' random order")
    p.add_argument("--cells", help="only these cells, e.g. A0,C3,G5 (default: the whole board)")
    p.add_argument("--plan", type=Path, help="use this plan file instead (from --write-plan)")
    p.add_argument("--write-plan", action="store_true", help="only write the session's plan to --out and exit")
    p.add_argument("--split", default="train", choices=("train", "test"), help="split of the episodes (default train)")
    p.add_argument("--countdown", type=float, default=1.0, help="seconds from prompt to 'go' (default 1)")
    p.add_argument("--timeout", type=float, default=15.0, help="prompt again after this many seconds (default 15)")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter between blocks")
    _mocap_options(p, required=False)
    p.add_argument("--dataset", type=Path, help="with --mocap: write the labelled dataset here when done")
    p.set_defaults(run=_run_record)


def add_import_mocap(imports) -> None:
    p = imports.add_parser("mocap", help="a recording plus its motion-capture export (generic CSV or OptiTrack "
                                         "Motive) as a labelled dataset")
    p.add_argument("recording", type=Path, help="folder written by `imureach record`")
    _mocap_options(p, required=True)
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write")
    p.add_argument("--split", choices=("train", "test"), help="split of the episodes (default: the recording's)")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(run=_run_import_mocap)


def _participant_options(p) -> None:
    p.add_argument("--participant", default="p1", help="participant name (default p1)")
    p.add_argument("--upper-arm", type=float, default=0.29, help="upper-arm length, m (default 0.29)")
    p.add_argument("--forearm", type=float, default=0.285, help="forearm length, m (default 0.285)")
    p.add_argument("--height", type=float, default=1.75, help="height, m (default 1.75)")
    p.add_argument("--arm", default="left", choices=("left", "right"), help="the arm wearing the bands")


def _mocap_options(p, required: bool) -> None:
    p.add_argument("--mocap", type=Path, nargs="+", required=required,
                   help="motion-capture export(s): generic CSV or Motive CSV, one per take")
    p.add_argument("--markers", help="names in the export, e.g. shoulder=LSHO,elbow=LELB,wrist=LWRA "
                                     "(default shoulder, elbow, wrist)")
    p.add_argument("--board-body", default="board",
                   help="Motive rigid body of the board (default board); 'none': markers already in the board frame")
    p.add_argument("--torso-body",
                   help="Motive rigid body on the sternum, the torso band's true rotation (default: torso, where the "
                        "take has it; generic layout: torso_qw..torso_qz columns)")
    p.add_argument("--episodes", default="events", choices=("events", "onsets"),
                   help="the recorder's episodes (default), or every motion onset in the stream")
    p.add_argument("--anchor", default="mocap", choices=("mocap", "imu"),
                   help="start episodes 0.3 s before the wrist marker moves (default), or keep the recorder's window")
    p.add_argument("--clock-offset", type=float,
                   help="seconds from mocap to Unix time, from a shared sync; skips the cross-correlation")
    p.add_argument("--torso-gaps", default="drop-band", choices=("drop-band", "drop-episodes"),
                   help="where the torso band dropped out longer than 0.1 s in an episode: build the dataset without "
                        "the torso band (default) or without those episodes")


def _run_record(args: argparse.Namespace) -> int:
    from imureach.record.plan import write_plan

    header, prompts = _header_and_plan(args)
    if args.write_plan:
        args.out.mkdir(parents=True, exist_ok=True)
        write_plan(list(header.plan), args.out / "plan.json")
        print(f"wrote {args.out / 'plan.json'}: {len(header.plan)} prompts in {header.plan[-1].block + 1} block(s)")
        return 0
    if args.source is None:
        raise InputError("--source is needed: serial:PORT, e.g. serial:/dev/ttyACM0")
    summary = _record(args, header, prompts)
    if summary is None:
        print(f"nothing recorded: no sample came from {args.source} (check the port, the cable and --protocol)",
              file=sys.stderr)
        return 1
    print(f"\n{summary.recorded} episodes recorded this run, {summary.remaining} to go; {summary.lost_samples} samples "
          f"lost, {summary.reconnects} reconnects, {summary.too_early} early starts, {summary.repeated} prompts "
          f"repeated -> {args.out}")
    if summary.remaining:
        print(f"continue with: imureach record --out {args.out} --resume --source {args.source}")
    if args.mocap and args.dataset and not summary.remaining:
        missing = [str(path) for path in args.mocap if not path.exists()]
        if missing:
            print(f"{', '.join(missing)} not there yet: once exported, run imureach import mocap {args.out} "
                  f"--mocap {' '.join(str(m) for m in args.mocap)} --out {args.dataset}")
        else:
            _build(args.out, args, args.dataset, split=None, overwrite=False)
    return 130 if summary.interrupted else 0


def _header_and_plan(args: argparse.Namespace):
    from imureach.data.meta import Participant, check_sample_rate
    from imureach.outputs import RECORDING, check_into
    from imureach.record.plan import PlanConfig, make_plan, read_plan
    from imureach.record.recording import HEADER_FILE, EpisodeWindow, RecordingHeader, read_recording

    if args.resume:
        recording = read_recording(args.out)
        done = recording.done_prompts()
        left = [p for p in recording.header.plan if p.number not in done]
        if not left:
            raise InputError(f"nothing left to record: all {len(done)} prompts of {args.out} are done; label it with "
                             f"`imureach import mocap {args.out} --mocap TAKE.csv --out DATASET`")
        return recording.header, left
    if not args.write_plan:
        check_into(args.out, RECORDING, command="record")  # never into a dataset, a checkpoint or a file
    if (args.out / HEADER_FILE).exists() and not args.write_plan:
        raise InputError(f"{args.out} already holds a recording; continue it with --resume or choose another --out")
    from imureach.data.board import Board

    check_sample_rate(args.rate, "--rate")  # before the 2 s window is counted in its samples
    board = Board()
    cells = tuple(args.cells.split(",")) if args.cells else None
    prompts = read_plan(args.plan) if args.plan else make_plan(board, PlanConfig(args.repeats, args.blocks, args.seed,
                                                                                    cells))
    participant = Participant(args.participant, args.upper_arm, args.forearm, args.height, args.arm)
    header = RecordingHeader(participant=participant, protocol=args.protocol, sample_rate_hz=args.rate,
                             plan=tuple(prompts), board=board,
                             window=EpisodeWindow(length=round(2.0 * args.rate)),  # 2 s, the paper's episodes
                             split=args.split, created_unix_s=time.time())
    return header, prompts


def _record(args: argparse.Namespace, header, prompts):
    import signal
    from threading import Event

    from imureach.record.recording import RecordingWriter
    from imureach.record.session import GuidedSession, SessionConfig
    from imureach.stream.sources import SerialConfig, decoder_options, make_source

    stop = Event()
    serial = SerialConfig(port="", protocol=header.protocol, baud=args.baud,
                          sample_rate_hz=header.sample_rate_hz,
                          decoder_options=decoder_options(header.protocol, args.legacy_units))
    source = make_source(args.source, stop, serial=serial, kinds=("serial",))
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        first = _from_first_sample(source, args.source)
        if first is None:
            return None
        sample, samples = first
        header = _with_bands_of(header, sample, args.resume)
        writer = RecordingWriter(args.out, header, resume=args.resume)  # only once the band answers
        writer.log("resumed" if args.resume else "started", prompts_left=len(prompts))
        session = GuidedSession(writer, prompts, SessionConfig(countdown_s=args.countdown,
                                                               prompt_timeout_s=args.timeout,
                                                               wait_for_enter=not args.yes))
        bands = ", with the torso band" if header.torso else ""
        print(f"recording {args.source} ({header.protocol}{bands}) into {args.out}: {len(prompts)} prompts; Ctrl-C "
              "stops and keeps every finished episode", flush=True)
        return session.run(samples)
    finally:
        source.close()


def _from_first_sample(source, where: str):
    """The first sample and the source's items from it on; None if it ends (or Ctrl-C) before one came."""
    import itertools

    from imureach.stream.sample import ImuSample

    try:  # from the announcement on: a Ctrl-C right after it (a slow start) is "nothing recorded" too
        print(f"waiting for the band on {where} ...", flush=True)
        items = iter(source)
        for item in items:
            if isinstance(item, ImuSample):
                return item, itertools.chain([item], items)
    except KeyboardInterrupt:
        pass
    return None


def _with_bands_of(header, sample, resume: bool):
    """A new recording records the bands the device has (its first sample has a torso reading or
    not); a resumed one keeps its own, and says what the device's differ in."""
    import dataclasses

    has_torso = sample.torso is not None
    if not resume:
        return dataclasses.replace(header, torso=has_torso)
    if has_torso and not header.torso:
        print("the band now has a torso IMU, but this recording was started without one: its readings are not "
              "recorded", file=sys.stderr, flush=True)
    elif header.torso and not has_torso:
        print("the band has no torso IMU now: this recording's torso channels stay empty (NaN) from here on "
              "(docs/recording.md says how the dataset treats the gap)", file=sys.stderr, flush=True)
    return header


def clock_line(clock: dict, given: bool = False) -> str:
    """One line on how a take's clock was put on the recording's (``BuildReport.clocks``)."""
    if given:
        return f"{clock['take']}: clock offset {clock['offset_s']:.3f} s as given (--clock-offset), not searched"
    start = ""
    if clock["start_error_s"] is not None:
        start = f", Capture Start Time off by {clock['start_error_s']:+.2f} s"
    line = (f"{clock['take']}: clock aligned on {clock['episodes_used']} of {clock['episodes_checked']} episodes "
            f"({clock['episodes_measured']} lined up on their own): offset {clock['offset_s']:.3f} s{start}, drift "
            f"{clock['drift_ppm']:+.1f} ppm, residual {clock['residual_ms']:.1f} ms (motion correlation "
            f"{clock['correlation']:.2f})")
    if clock["episodes_measured"] * 2 < clock["episodes_checked"]:
        line += "; fewer than half its episodes line up: check that the take belongs to this recording"
    return line


def _run_import_mocap(args: argparse.Namespace) -> int:
    _build(args.recording, args, args.out, split=args.split, overwrite=args.overwrite)
    return 0


def _build(folder: Path, args: argparse.Namespace, out: Path, split: str | None, overwrite: bool) -> None:
    from imureach.data.dataset import read_dataset, write_dataset
    from imureach.data.summary import summarize
    from imureach.record.build import BuildConfig, build_dataset
    from imureach.record.mocap import MarkerNames, read_mocap
    from imureach.record.recording import read_recording

    board_body = None if args.board_body == "none" else args.board_body
    names = MarkerNames.parse(args.markers, board_body, args.torso_body)
    takes = [read_mocap(path, names) for path in args.mocap]
    config = BuildConfig(episodes=args.episodes, anchor=args.anchor, clock_offset_s=args.clock_offset, split=split,
                         torso_gaps=args.torso_gaps)
    dataset, report = build_dataset(read_recording(folder), takes, config)
    for clock in report.clocks:
        print(clock_line(clock, given=args.clock_offset is not None))
    for moved in report.moved:
        edge = ("starts before the recording's first sample", "later") if moved["samples"] > 0 else \
            ("ends after the recording's last sample (stopped right after it?)", "earlier")
        print(f"{moved['episode']}: its window {edge[0]}: moved {abs(moved['samples'])} samples {edge[1]}, the motion "
              "is still covered", file=sys.stderr)
    for rejected in report.rejected:
        print(f"left out {rejected['episode']}: {rejected['reason']}", file=sys.stderr)
    if report.torso_dropped:
        print(f"the dataset is built without the torso band: {report.torso_dropped}; --torso-gaps drop-episodes "
              "keeps it and leaves those episodes out", file=sys.stderr)
    if report.torso_rotation not in (None, "kept"):
        print(report.torso_rotation, file=sys.stderr)
    if report.prompted_elsewhere:
        print(f"{report.prompted_elsewhere} episodes ended in another cell than prompted (labelled where the hand was)",
              file=sys.stderr)
    write_dataset(dataset, out, overwrite=overwrite)
    print("\n".join(summarize(read_dataset(out), str(out))))
