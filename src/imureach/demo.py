"""``imureach demo``: every stage of the system, end to end, on embedded defaults."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from imureach.atomic import write_json
from imureach.data.dataset import Dataset, read_dataset, write_dataset
from imureach.data.summary import summarize
from imureach.eval.evaluate import (
    evaluate_baselines,
    evaluate_checkpoint,
    results_table,
    write_results,
)
from imureach.eval.metrics import errors_mm
from imureach.models.checkpoint import Checkpoint, load_checkpoint
from imureach.models.registry import model_kind, predict
from imureach.outputs import DEMO, check_into
from imureach.sim.campaigns import campaign
from imureach.sim.config import SimulatorConfig, TorsoConfig
from imureach.sim.simulator import simulate_dataset
from imureach.train.data import episode_arrays
from imureach.train.default_models import target_folder, train_pair
from imureach.train.profiles import TrainingProfile, training_profile
from imureach.viz.dataset import plot_coverage, plot_episode
from imureach.viz.evaluation import plot_error_over_time, plot_heatmaps
from imureach.viz.motion import plot_error_over_motion

# the demo stops the wrist models' and LSTM-Pos' trainings 2 epochs after their best held-out epoch:
# on the default campaign the quick profile's models peak at epoch 3-7 of 8
DEMO_PATIENCE = 2
POSTERIOR = "posterior"  # the cell-posterior model's folder in models/, on the chosen wrist model
MODELS = ("wrist", "armvec", "lstm_pos", "lstm_pos_armvec", POSTERIOR)  # the folders the demo trains


@dataclasses.dataclass
class DemoContext:
    out: Path
    seed: int
    profile: str = "quick"  # the training profile (train/profiles.py); "tiny" for a smoke run
    chosen: str = "wrist"  # the wrist kind whose LSTM-Pos streams and meets the hand: the better one held out
    # `demo --rerun`: the 3-D recording (imureach.viz.rerun_view.RerunView) of the streaming and
    # rendezvous stages, or None
    view: object | None = None
    results: list[str] = dataclasses.field(default_factory=list)  # lines for the final summary
    # `demo --torso`: the participants wear the third band, on the sternum: the campaign records it,
    # the armvec model reads it, the simulated device sends it (framed protocol), the study wears it
    torso: bool = False

    @property
    def reaches(self) -> int:
        """Reaches streamed, and per participant in the rendezvous: the tiny smoke run plays two (real time)."""
        return 2 if self.profile == "tiny" else 4


def demo_campaign(ctx: DemoContext) -> SimulatorConfig:
    """The paper's protocol; the tiny profile's smoke run draws the tiny campaign (84 / 42 reaches);
    with the torso band where the demo has one (the arm's readings are the same)."""
    config = campaign("tiny", ctx.seed) if ctx.profile == "tiny" else SimulatorConfig(seed=ctx.seed)
    return dataclasses.replace(config, torso=TorsoConfig(enabled=True)) if ctx.torso else config


def _simulate(ctx: DemoContext) -> None:
    path = ctx.out / "dataset"
    config = demo_campaign(ctx)
    write_dataset(simulate_dataset(config), path, overwrite=True)
    dataset = read_dataset(path)
    print("\n".join("    " + line for line in summarize(dataset, str(path))))
    ctx.results.append(f"dataset: {path} ({dataset.n_episodes} episodes)")


def _figures(ctx: DemoContext) -> None:
    dataset = read_dataset(ctx.out / "dataset")
    figures = [plot_coverage(dataset, ctx.out / "figures" / "coverage.png")]
    for episode in (0, 1, 2):
        figures.append(plot_episode(dataset, episode, ctx.out / "figures" / f"episode_{episode}.png"))
    ctx.results.append(f"figures: {', '.join(str(f) for f in figures)}")


def _train(ctx: DemoContext) -> None:
    dataset = read_dataset(ctx.out / "dataset")
    profile = training_profile(ctx.profile).with_seed(ctx.seed).with_patience(DEMO_PATIENCE)
    wrists = {}
    for kind, label in (("wrist", "the paper's wrist MLP"), ("armvec", "armvec (arm vector + shoulder head)")):
        wrist, target = train_pair(dataset, profile, ctx.out / "models", wrist_kind=kind,
                                   torso_inputs=ctx.torso and kind == "armvec")
        wrists[kind] = wrist
        print(f"    {label}: {wrist.parameter_count} parameters; LSTM-Pos on it: validation error "
              f"{target.metrics['val_mm']:.1f} mm")
    held_out = {kind: held_out_wrist_mm(wrist, dataset) for kind, wrist in wrists.items()}
    ctx.chosen = min(held_out, key=held_out.get)
    print("    wrist error on the held-out training session: "
          + ", ".join(f"{kind} {mm:.1f} mm" for kind, mm in held_out.items())
          + f"; streaming uses LSTM-Pos on {ctx.chosen}, the robot LSTM-Pos and the cell-posterior model on it")
    posterior = _train_posterior(ctx, dataset, wrists[ctx.chosen], profile)
    print(f"    the cell-posterior model on {ctx.chosen}: {posterior.parameter_count} parameters; validation error "
          f"{posterior.metrics['val_mm']:.1f} mm (every step from the reach's start)")
    write_json(ctx.out / "models" / "chosen.json", {"wrist_kind": ctx.chosen, "target": target_folder(ctx.chosen),
                                                    "posterior": POSTERIOR, "held_out_wrist_mm": held_out})
    ctx.results.append("models: " + ", ".join(str(ctx.out / "models" / name) for name in MODELS))


def _train_posterior(ctx: DemoContext, dataset: Dataset, wrist: Checkpoint, profile: TrainingProfile) -> Checkpoint:
    """The stateful target model that gives a distribution over the board's cells (from the raw
    channels and the wrist estimates, one step per sample from the reach's start), on ``wrist``: the
    model the robot acts on without waiting for a window."""
    from imureach.models.checkpoint import save_checkpoint
    from imureach.models.posterior.config import PosteriorModelConfig
    from imureach.train.recurrent import train_recurrent

    # every epoch of the profile's: its held-out error still falls at the last, with dips of 2-3
    # epochs on the way (115 mm at epoch 8, 117 and 116 after it, 108 at 19 on the default campaign)
    every_epoch = dataclasses.replace(profile.recurrent, patience=0)
    checkpoint = train_recurrent(dataset, wrist, PosteriorModelConfig(input="raw+positions"), every_epoch)
    save_checkpoint(checkpoint, ctx.out / "models" / POSTERIOR)
    return checkpoint


def held_out_wrist_mm(wrist: Checkpoint, dataset: Dataset) -> float:
    """Mean wrist error (mm) on the training split's session held out for validation: where two
    wrist models are compared without the test split."""
    train = episode_arrays(dataset, "train")
    held_out = np.isin(train.session, wrist.metrics["validation_sessions"])
    estimates = predict(wrist, train.imu[held_out], train.body_m[held_out], session=train.donnings[held_out])
    return float(errors_mm(estimates, train.wrist[held_out]).mean())


def _evaluate(ctx: DemoContext) -> None:
    dataset = read_dataset(ctx.out / "dataset")
    models = {name: load_checkpoint(ctx.out / "models" / name) for name in MODELS}
    results = [evaluate_checkpoint(model, dataset, name=_label(name, model)) for name, model in models.items()]
    results += evaluate_baselines(dataset, models[ctx.chosen])
    table = results_table(results)
    print("\n".join("    " + line for line in table))
    out = ctx.out / "evaluation"
    write_results(results, out / "results.json")
    plot_error_over_time([r for r in results if r.kind == "target"], dataset.meta.sample_rate_hz,
                         out / "error_over_time.png")
    chosen = results[MODELS.index(target_folder(ctx.chosen))]
    plot_heatmaps(chosen, dataset.meta.board, out / f"heatmap_{target_folder(ctx.chosen)}.png")
    plot_error_over_motion(results, out / "error_over_motion.png")
    ctx.results += ["test errors (mm):", *table, f"evaluation: {out}"]


def _label(folder: str, checkpoint: Checkpoint) -> str:
    """Evaluation names that tell the two LSTM-Pos apart: the target's label and its wrist model's."""
    kind = model_kind(checkpoint.kind)
    if checkpoint.wrist is None:
        return kind.label(checkpoint.model.config)
    wrist = model_kind(checkpoint.wrist.kind).label(checkpoint.wrist.model.config)
    return f"{kind.label(checkpoint.model.config)} on {wrist}"


def _stream(ctx: DemoContext) -> None:
    """Simulated reaches through the simulated serial device (legacy protocol, a real pty, 60 Hz)
    and the streaming predictor on ONNX Runtime; how the prediction converges, and the latency."""
    import threading

    import numpy as np

    from imureach.models.export import export_onnx
    from imureach.sim.band import DeviceConfig, SimulatedDevice
    from imureach.stream.pipeline import Pipeline
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor
    from imureach.stream.sources import SerialConfig, SerialSource

    model = ctx.out / "models" / target_folder(ctx.chosen)
    export_onnx(load_checkpoint(model))
    truths: list[dict] = []
    reaches = ctx.reaches
    protocol = "framed" if ctx.torso else "legacy"  # only the framed protocol carries a third band
    device = SimulatedDevice(DeviceConfig(protocol=protocol, reaches=reaches, rest_s=0.5, seed=ctx.seed + 1000,
                                          device_seed=ctx.seed, torso=ctx.torso),
                             link=ctx.out / "device")
    port = device.plug()
    source = SerialSource(SerialConfig(port=str(ctx.out / "device"), protocol=protocol))
    predictions: list[list[float] | None] = []  # index = the device's sample number (nothing is lost on a pty)
    latencies: list[float] = []
    predictor = StreamingPredictor(load_checkpoint(model), PredictorConfig(runtime="onnx"))
    pipeline = Pipeline(source, predictor, [], on_message=watcher(predictions, latencies, truths, ctx.view))
    def play() -> None:
        device.run(on_reach=truths.append)
        time.sleep(0.3)  # the last bytes are still on their way through the pty
        source.close()

    player = threading.Thread(target=play)
    print(f"    device on {port}: {reaches} reaches, legacy protocol, 60 Hz")
    player.start()
    counters = pipeline.run()
    player.join()
    device.close()
    frames = (60, 80, 99, 119)  # t = 1, 1.33, 1.65, 2 s after the episode's first frame, as in evaluation
    print("    target error (mm) at t = 1, 1.33, 1.65, 2 s of each reach (-- before the first window is full):")
    for reach, truth in enumerate(truths):
        cells = []
        for frame in frames:
            index = truth["first_seq"] + frame
            target = predictions[index] if index < len(predictions) else None
            error = None if target is None else 1000 * np.linalg.norm(np.subtract(target, truth["final_wrist_m"]))
            cells.append("    --" if error is None else f"{error:6.0f}")
        print(f"      reach {reach} to {truth['target_cell']}: " + "  ".join(cells))
    warm = np.array(latencies[60:]) * 1000
    p50, p99 = np.percentile(warm, 50), np.percentile(warm, 99)
    line = (f"streaming: {counters['predictions']} predictions, {counters['decoder_lost']} samples lost, latency "
            f"(last byte read to prediction) p50 {p50:.2f} ms, p99 {p99:.2f} ms")
    print("    " + line)
    ctx.results.append(line)


def watcher(predictions: list, latencies: list[float], truths: list[dict], view) -> Callable[[dict, dict], None]:
    """The streaming stage's per-message hook: each message's target (``predictions``, by the
    device's sample number) and latency (s); with a ``view``, the message drawn beside the truth of
    the device's reach it belongs to (``truths``, as the device plays them)."""
    def watch(message: dict, _truth: dict) -> None:
        latencies.append(message["published_s"] - message["received_s"])
        if view is not None:
            view.log_stream(message, reach_truth(truths, len(predictions)))
        predictions.append(message["target_m"])

    return watch


def reach_truth(truths: list[dict], seq: int) -> dict | None:
    """The truth of the reach that the device's sample ``seq`` belongs to (None: before the first)."""
    return next((truth for truth in reversed(truths) if truth["first_seq"] <= seq), None)


def _rendezvous(ctx: DemoContext) -> None:
    """Short rendezvous studies on the same reaches, each reach through the streaming predictor into
    the planner: the robot on LSTM-Pos (the paper's), then on the cell posterior (it moves on the
    distribution from the reach's first samples and to the stopped hand), then that one with each
    person's measures and self-calibration from the hand-overs (docs/calibration.md)."""
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    studies = (("lstm_pos", target_folder(ctx.chosen), {}), ("posterior", POSTERIOR, {}),
               ("posterior-calibrated", POSTERIOR, {"measured_body": True, "self_calibrate": True}))
    titles = {"lstm_pos": f"LSTM-Pos on {ctx.chosen} (the paper's model):",
              "posterior": f"the cell-posterior model on {ctx.chosen} (acts on the distribution):",
              "posterior-calibrated": "the cell-posterior model with each person's measures and self-calibration "
                                      "from the hand-overs:"}
    files = []
    for number, (name, folder, condition) in enumerate(studies):
        model = ctx.out / "models" / folder
        config = StudyConfig(reaches=ctx.reaches, torso=ctx.torso, **condition)
        first = number == 0
        out = ctx.out / ("rendezvous" if first else f"rendezvous-{name}")  # the paper's robot's as before
        result = run_study(load_checkpoint(model), config, out, str(model),
                           show_trials=3 if first else 1, progress=False, view=_study_view(ctx.view) if first else None)
        if first:
            print("    " + result.table[0])  # what success means, once
        print(f"    {titles[name]}")
        print("\n".join("    " + line for line in result.table[1:]))
        ctx.results += [f"rendezvous, {titles[name].removesuffix(':')}", *result.table[1 if first else 2:]]
        files += result.files[1:3]
    ctx.results.append(f"rendezvous figures: {', '.join(str(f) for f in files)}")


def _open_view(path: Path | None):
    """The RerunView of ``demo --rerun FILE.rrd`` on the standard board (the demo's), or None."""
    if path is None:
        return None
    from imureach.viz.rerun_setup import SinkConfig
    from imureach.viz.rerun_view import RerunView, ViewConfig

    return RerunView(ViewConfig(sinks=SinkConfig(save=path)))


STAGES: list[tuple[str, Callable[[DemoContext], None]]] = [
    ("simulate the paper's protocol (840 train / 336 test reaches; --profile tiny: 84 / 42)", _simulate),
    ("draw the dataset's figures", _figures),
    ("train the paper's wrist MLP and the armvec wrist model, LSTM-Pos on each, and the cell-posterior model",
     _train),
    ("evaluate them against the baselines on the test split", _evaluate),
    ("stream simulated reaches through the simulated serial device and the predictor", _stream),
    ("the robot: a Panda meets the hand of three participants (two unseen), predictive vs reactive, on each "
     "target model, then calibrated", _rendezvous),
]


def _study_view(view):
    """The study's reaches on their own timeline in the demo's recording (None without one)."""
    if view is None:
        return None
    from imureach.viz.rerun_study import StudyView

    return StudyView(view)


def run_demo(out: Path, seed: int = 0, profile: str = "quick", rerun: Path | None = None, torso: bool = False) -> int:
    """``rerun``: an .rrd file for the 3-D recording of the streaming and rendezvous stages;
    ``torso``: the participants wear the third band (DemoContext.torso)."""
    ctx = DemoContext(out=Path(out), seed=seed, profile=profile, torso=torso)
    training_profile(profile)  # an unknown name is refused before anything is written
    # the demo replaces its own dataset/ and models/: only in a new or empty folder, or an earlier demo's
    check_into(ctx.out, DEMO, command="demo", strict=True)
    ctx.view = _open_view(rerun)  # a bad path, or no rerun-sdk, refused before any stage
    write_json(ctx.out / DEMO.markers[0], {"seed": seed, "profile": profile, "torso": torso})
    started = time.perf_counter()
    try:
        _run_stages(ctx)
    finally:
        if ctx.view is not None:
            ctx.view.close()
    print(f"\nimureach demo finished in {time.perf_counter() - started:.1f} s")
    for line in ctx.results:
        print(f"  {line}")
    return 0


def _run_stages(ctx: DemoContext) -> None:
    for number, (title, stage) in enumerate(STAGES, start=1):
        print(f"[{number}/{len(STAGES)}] {title} ...", flush=True)
        begun = time.perf_counter()
        stage(ctx)
        print(f"    done in {time.perf_counter() - begun:.1f} s", flush=True)
