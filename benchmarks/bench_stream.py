"""The real-time path, measured: latency per sample through the pseudo-terminal with PyTorch and
with ONNX Runtime, a sustained 60 Hz run counting lost samples, the highest rate kept up with, and
a machine loaded by other processes: the libraries' default thread pools against one thread.

The device runs in its own process on the second core; the streaming loop (decoder, predictor,
ZeroMQ publisher) on the first core alone; a subscriber in the device's process receives every
message, so "lost" covers the whole chain. Latency is independent of the weights, so by default
the models are the default architectures, untrained (pass --model to use a trained checkpoint).

    python benchmarks/bench_stream.py [--seconds 60] [--sustained-minutes 10] [--loaded-samples 600] [--model CKPT]
        [--models-seconds 30]

``--models-seconds`` also runs each target kind (LSTM-Pos, the recurrent model, the cell-posterior
model, each with the wrist MLP, default architectures, untrained) side by side with ONNX Runtime.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

from _report import write_section

from imureach.features.sets import feature_channels
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.registry import model_kind
from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.models.wrist import WristMLP, WristModelConfig
from imureach.sim.band import DeviceConfig, SimulatedDevice
from imureach.stream.pipeline import Pipeline, PipelineConfig
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import ZmqSink
from imureach.stream.sources import SerialConfig, SerialSource
from imureach.stream.threads import pin_threads

ADDRESS = "tcp://127.0.0.1:56800"


def default_models(folder: Path) -> Path:
    """The default wrist MLP and LSTM-Pos, untrained, saved and exported."""
    torch.manual_seed(0)
    channels = feature_channels("all")
    wrist = Checkpoint(WristMLP(WristModelConfig(), len(channels)), "wrist", channels, 60.0, "untrained")
    target = Checkpoint(TargetLSTM(TargetModelConfig(), 3), "target", (), 60.0, "untrained", wrist=wrist)
    save_checkpoint(target, folder)
    export_onnx(load_checkpoint(folder))
    return folder


TARGET_KINDS = ("target", "recurrent", "posterior")  # LSTM-Pos, then the stateful kinds


def kind_models(folder: Path) -> dict[str, Path]:
    """Each target kind's default architecture on positions, untrained, with the default wrist MLP,
    saved and exported: name -> folder."""
    torch.manual_seed(0)
    channels = feature_channels("all")
    wrist = Checkpoint(WristMLP(WristModelConfig(), len(channels)), "wrist", channels, 60.0, "untrained")
    out = {}
    for name in TARGET_KINDS:
        kind = model_kind(name)
        config = kind.config_type()
        target = Checkpoint(kind.build(config, 3), name, (), 60.0, "untrained", wrist=wrist)
        save_checkpoint(target, folder / name)
        export_onnx(load_checkpoint(folder / name))
        out[kind.label(config)] = folder / name
    for mount_frame in (False, True):  # LSTM-Pos on the best wrist model, as it reads the bands then and now
        name = "armvec_mount" if mount_frame else "armvec"
        target = Checkpoint(TargetLSTM(TargetModelConfig(), 3), "target", (), 60.0, "untrained",
                            wrist=armvec_wrist(mount_frame))
        save_checkpoint(target, folder / name)
        export_onnx(load_checkpoint(folder / name))
        out[f"lstm_pos[positions] on armvec{' in the mount frame' if mount_frame else ''}"] = folder / name
    return out


def armvec_wrist(mount_frame: bool) -> Checkpoint:
    """The armvec wrist model's default architecture, untrained; in the mount frame with the device
    calibration of the simulated band (fitted on the default campaign's training split, as training
    fits it), so the stream fits and uses the band's mount as a trained model's would."""
    from imureach.features.device import fit_device
    from imureach.models.armvec import ArmVecMLP, ArmVecModelConfig
    from imureach.sim.config import SimulatorConfig
    from imureach.sim.simulator import simulate_dataset

    channels = feature_channels("all")
    model = ArmVecMLP(ArmVecModelConfig(mount_frame=mount_frame), len(channels))
    if mount_frame:
        model.set_device(fit_device(simulate_dataset(SimulatorConfig()).imu("train")))
    return Checkpoint(model, "armvec", channels, 60.0, "untrained")


def device_process(link: str, protocol: str, rate_hz: float, seconds: float, ready, result) -> None:
    """Child: the simulated device at ``rate_hz`` for ``seconds``, and a subscriber counting messages."""
    os.sched_setaffinity(0, {1 % os.cpu_count()})
    from imureach.stream.listen import Listener

    listener, received = Listener(ADDRESS), [0]

    def count() -> None:
        """Predictions, until none for 10 s (the stream's status and counters messages go on)."""
        last = time.monotonic()
        while time.monotonic() - last < 10.0:
            for message in listener.messages(timeout_s=1.0):
                if "topic" not in message:
                    received[0] += 1
                    last = time.monotonic()
                elif time.monotonic() - last >= 10.0:
                    break

    counter = threading.Thread(target=count)
    counter.start()
    reaches = int(np.ceil(seconds * rate_hz / (120 + rate_hz)))
    device = SimulatedDevice(DeviceConfig(protocol=protocol, sample_rate_hz=rate_hz, rest_s=1.0, reaches=reaches),
                             link=Path(link))
    device.plug()
    ready.set()
    time.sleep(1.0)  # the reader opens the port
    device.run()
    counter.join()
    device.close()
    result.put({"sent": device.counters["samples_sent"], "received": received[0],
                "dropped_bytes": device.counters["bytes_dropped"]})


def serial_run(model: Path, runtime: str, protocol: str, rate_hz: float, seconds: float, poll: str = "block",
               warm: bool = True) -> dict:
    """Latency (last byte read -> published) of every sample of one run, and the loss counts."""
    link = str(Path(tempfile.mkdtemp()) / "device")
    context = mp.get_context("spawn")
    ready, result = context.Event(), context.Queue()
    sink = ZmqSink(ADDRESS)
    child = context.Process(target=device_process, args=(link, protocol, rate_hz, seconds, ready, result))
    child.start()
    ready.wait(60)
    predictor = StreamingPredictor(load_checkpoint(model), PredictorConfig(runtime=runtime))
    source = SerialSource(SerialConfig(port=link, protocol=protocol, poll=poll))
    latencies, computes = [], []

    def watch(message: dict, truth: dict) -> None:
        latencies.append(message["published_s"] - message["received_s"])
        computes.append(message["compute_ms"] / 1000)

    config = PipelineConfig() if warm else PipelineConfig(warm_lead_s=None)
    pipeline = Pipeline(source, predictor, [sink], config, on_message=watch)
    stopper = threading.Thread(target=lambda: (child.join(), source.close()))
    stopper.start()
    counters = pipeline.run()
    stopper.join()
    sink.close()
    outcome = result.get(timeout=10)
    steady = np.array(latencies[int(rate_hz):]) * 1000  # the first second: caches and first-call set-up
    return {"runtime": runtime, "poll": poll + (", warm" if warm and poll == "spin" else ""), "rate_hz": rate_hz,
            "seconds": seconds, "p50_ms": np.percentile(steady, 50), "p99_ms": np.percentile(steady, 99),
            "max_ms": steady.max(), "compute_p50_ms": np.median(computes) * 1000,
            "decoded": counters["decoder_samples"], "lost": counters["decoder_lost"] + counters["decoder_resyncs"],
            **outcome}


def throughput(model: Path, runtime: str, samples: int = 3000) -> float:
    """Samples per second the predictor and publisher sustain when samples arrive back to back."""
    predictor = StreamingPredictor(load_checkpoint(model), PredictorConfig(runtime=runtime, onset="none"))
    rng = np.random.default_rng(0)
    values = rng.standard_normal((samples, 18)).astype(np.float32)
    sink = ZmqSink(ADDRESS)
    items = [ImuSample(v, 0.0) for v in values]

    class Source:
        channels = predictor.channels
        sample_rate_hz, description, counters = 60.0, "memory", {}

        def __iter__(self):
            return iter(items)

    start = time.perf_counter()
    Pipeline(Source(), predictor, [sink]).run()
    elapsed = time.perf_counter() - start
    sink.close()
    return samples / elapsed


def burn(cpus: list[int], deadline: float) -> None:
    """Child: one core's worth of load (a busy loop) until ``deadline`` (time.time()), on any of ``cpus``."""
    os.sched_setaffinity(0, cpus)
    while time.time() < deadline:
        pass


def paced_replay(model: Path, runtime: str, pinned: bool, samples: int, cpus: list[int], result) -> None:
    """Child: ``samples`` random IMU samples through the predictor at 60 Hz, as `imureach stream` replays a
    recording; latency of each from the moment it is due to its prediction. ``pinned``: one thread, as the
    commands set it (imureach.stream.threads); else the libraries' defaults, a thread per core."""
    os.sched_setaffinity(0, cpus)  # every core, as a process started on a loaded machine
    if pinned:
        pin_threads(1)
    else:
        torch.set_num_threads(len(cpus))  # PyTorch's default on a machine of len(cpus) cores
    config = PredictorConfig(runtime=runtime, onset="none", onnx_threads=1 if pinned else None)
    predictor = StreamingPredictor(load_checkpoint(model), config)
    values = np.random.default_rng(0).standard_normal((samples + 60, 18)).astype(np.float32)
    for v in values[:60]:  # the first window: first-call set-up, not measured
        predictor.step(ImuSample(v, time.perf_counter()))
    latencies, period, start = [], 1.0 / 60.0, time.perf_counter() + 0.1
    for i, v in enumerate(values[60:]):
        due = start + i * period
        time.sleep(max(0.0, due - time.perf_counter()))
        predictor.step(ImuSample(v, due))
        latencies.append(time.perf_counter() - due)
    ms = np.array(latencies) * 1000
    result.put({"runtime": runtime, "threads": "one" if pinned else "default", "torch_threads": torch.get_num_threads(),
                "samples": samples, "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                "max_ms": float(ms.max()), "late_over_16ms": int((ms > 1000 / 60).sum())})


def loaded(model: Path, samples: int, cpus: list[int]) -> list[dict]:
    """Default threads and one thread, each runtime, while one busy process per core runs beside them."""
    context = mp.get_context("spawn")
    runs = [(runtime, pinned) for runtime in ("torch", "onnx") for pinned in (False, True)]
    deadline = time.time() + len(runs) * (samples / 60 + 30)  # the load ends by itself, whatever happens here
    burners = [context.Process(target=burn, args=(cpus, deadline), daemon=True) for _ in cpus]
    for burner in burners:
        burner.start()
    results = []
    try:
        for runtime, pinned in runs:
            queue = context.Queue()
            child = context.Process(target=paced_replay, args=(model, runtime, pinned, samples, cpus, queue))
            child.start()
            results.append(_result_of(child, queue))
            child.join()
            print(results[-1], flush=True)
    finally:
        for burner in burners:
            burner.terminate()
            burner.join()
    return results


def _result_of(child, queue) -> dict:
    """The child's result, or an error as soon as it died without one."""
    import queue as queues

    while True:
        try:
            return queue.get(timeout=1.0)
        except queues.Empty:
            if not child.is_alive():
                raise RuntimeError(f"the replay process ended (exit code {child.exitcode}) without a result") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each latency run")
    parser.add_argument("--sustained-minutes", type=float, default=10.0, help="length of the sustained run (0: skip)")
    parser.add_argument("--loaded-samples", type=int, default=600,
                        help="samples per run on the loaded machine (0: skip)")
    parser.add_argument("--model", type=Path, help="a trained target checkpoint (exported); default: untrained")
    parser.add_argument("--models-seconds", type=float, default=30.0,
                        help="length of each target kind's run side by side (0: skip)")
    args = parser.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {0})
    torch.set_num_threads(1)
    model = args.model or default_models(Path(tempfile.mkdtemp()) / "target")
    variants = [("torch", "block", False), ("onnx", "block", False), ("torch", "spin", True), ("onnx", "spin", False),
                ("onnx", "spin", True)]
    runs = [serial_run(model, runtime, "legacy", 60.0, args.seconds, poll, warm) for runtime, poll, warm in variants]
    for run in runs:
        print(run)
    rates = {runtime: throughput(model, runtime) for runtime in ("torch", "onnx")}
    print(rates)
    fast = serial_run(model, "onnx", "framed", 600.0, 20.0)
    print(fast)
    sustained = (serial_run(model, "onnx", "legacy", 60.0, args.sustained_minutes * 60, "spin")
                 if args.sustained_minutes else None)
    print(sustained)
    load = loaded(model, args.loaded_samples, cpus) if args.loaded_samples else []
    kinds = kind_runs(args.models_seconds) if args.models_seconds else []
    command = " ".join(["python benchmarks/bench_stream.py", *sys.argv[1:]])
    results = {"runs": runs, "rates_per_s": rates, "fast": fast, "sustained": sustained, "loaded": load,
               "kinds": kinds}
    write_section("stream", command, report(runs, rates, fast, sustained, load, len(cpus)) + kinds_report(kinds),
                  _plain(results))


KIND_VARIANTS = (("block", False), ("spin", True))
P99_GOAL_MS = 0.9


def kind_runs(seconds: float) -> list[dict]:
    """Every target kind through the pseudo-terminal with ONNX Runtime, blocking reads and spinning
    warmed ones, one after another in this run."""
    models = kind_models(Path(tempfile.mkdtemp()))
    runs = []
    for label, folder in models.items():
        for poll, warm in KIND_VARIANTS:
            run = serial_run(folder, "onnx", "legacy", 60.0, seconds, poll, warm)
            runs.append({"model": label, **run})
            print(runs[-1])
    return runs


def kinds_report(kinds: list[dict]) -> str:
    if not kinds:
        return ""
    rows = "\n".join(f"| {r['model']} | {r['poll']} | {r['p50_ms']:.3f} | "
                     f"{r['p99_ms']:.3f} | {r['max_ms']:.3f} | {r['compute_p50_ms']:.3f} | {r['lost']} |"
                     for r in kinds)
    first = {r["poll"]: r for r in kinds if r["model"] == kinds[0]["model"]}
    ratios = "; ".join(
        f"{r['model']} ({r['poll']}): p99 {r['p99_ms'] / first[r['poll']]['p99_ms']:.2f} x {kinds[0]['model']}'s, "
        f"{'below' if r['p99_ms'] < P99_GOAL_MS else 'not below'} {P99_GOAL_MS} ms"
        for r in kinds if r["model"] != kinds[0]["model"])
    seconds = kinds[0]["seconds"]
    return "\n".join(["", "", f"The target kinds side by side (each with the wrist MLP on every sample, and LSTM-Pos "
                       "also on the armvec wrist model, reading the bands as they come and in the mount's frames, "
                       "which learns the mount from the stream's samples at rest; default "
                       f"architectures, untrained: latency does not depend on the weights), ONNX Runtime, legacy "
                       f"protocol through the pseudo-terminal at 60 Hz, {seconds:.0f} s each, one after another in "
                       "this run; the stateful kinds step once per sample from the reach's start, the posterior "
                       "model also gives its distribution over the 42 cells:", "",
                       "| target model | port read | p50 ms | p99 ms | max ms | model time p50 ms | lost |",
                       "|---|---|---:|---:|---:|---:|---:|", rows, "", f"Same run: {ratios}."])


def _plain(value):
    """JSON-ready: NumPy numbers as Python ones."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value.item() if isinstance(value, np.generic) else value


def loaded_report(load: list[dict], cores: int) -> list[str]:
    if not load:
        return []
    by = {(r["runtime"], r["threads"]): r for r in load}
    rows = "\n".join(f"| {r['runtime']} | {r['threads']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} | "
                     f"{r['late_over_16ms']} |" for r in load)
    ratios = "; ".join(
        f"{runtime}: p99 {by[runtime, 'default']['p99_ms'] / by[runtime, 'one']['p99_ms']:.1f}x, "
        f"max {by[runtime, 'default']['max_ms'] / by[runtime, 'one']['max_ms']:.1f}x" for runtime in ("torch", "onnx"))
    return ["", f"Loaded machine: {cores} busy processes (one per core) beside the predictor, {load[0]['samples']} "
                "samples replayed at 60 Hz per run (latency from the moment a sample is due to its prediction), "
                "the libraries' default thread pools (a thread per core: PyTorch "
                f"{by['torch', 'default']['torch_threads']}, ONNX Runtime its own default) against one thread, as "
                "`imureach stream` and `imureach robot` set them (`--threads`):",
            "", "| runtime | threads | p50 ms | p99 ms | max ms | later than one period (16.7 ms) |",
            "|---|---|---:|---:|---:|---:|", rows, "",
            f"Default threads / one thread, same run: {ratios}. With a pool of a thread per core, each PyTorch "
            "operator waits until every one of its threads has had a turn on a core that other processes hold; "
            "how much that costs grows with the load beside it."]


def report(runs: list[dict], rates: dict, fast: dict, sustained: dict | None, load: list[dict],
           cores: int) -> str:
    torch_run, onnx_run, torch_spin, onnx_spin, onnx_warm = runs
    rows = "\n".join(
        f"| {r['runtime']} | {r['poll']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} "
        f"| {r['compute_p50_ms']:.3f} | "
        f"{r['sent']} | {r['decoded']} | {r['received']} | {r['lost']} |" for r in runs)
    lines = [
        "Latency per sample from the frame's last byte read to its prediction published (wrist MLP on every sample, "
        f"LSTM-Pos on every sample once a window is full), legacy protocol through the pseudo-terminal at 60 Hz, "
        f"{torch_run['seconds']:.0f} s per runtime, the streaming loop alone on one core:",
        "",
        "| runtime | port read | p50 ms | p99 ms | max ms | model time p50 ms | sent | decoded "
        "| received by subscriber | lost |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        rows,
        "",
        f"ONNX Runtime / PyTorch, same run: p50 {onnx_run['p50_ms'] / torch_run['p50_ms']:.2f}, "
        f"p99 {onnx_run['p99_ms'] / torch_run['p99_ms']:.2f}; spinning / blocking reads with ONNX Runtime: p50 "
        f"{onnx_spin['p50_ms'] / onnx_run['p50_ms']:.2f}, p99 {onnx_spin['p99_ms'] / onnx_run['p99_ms']:.2f}; "
        "warming the models 2.5 ms before each sample is due / not: "
        f"p50 {onnx_warm['p50_ms'] / onnx_spin['p50_ms']:.2f}, "
        f"p99 {onnx_warm['p99_ms'] / onnx_spin['p99_ms']:.2f}. "
        "A blocking read lets the core sleep for most of each 16.7 ms period, and the next sample then finds "
        "caches and clocks cold: the same inference costs several times what it costs back to back.",
        "",
        f"Highest rate the loop keeps up with (samples back to back, one core): PyTorch {rates['torch']:.0f} /s, "
        f"ONNX Runtime {rates['onnx']:.0f} /s (ratio {rates['onnx'] / rates['torch']:.2f}). Through the pty at "
        f"{fast['rate_hz']:.0f} Hz (framed, ONNX Runtime, {fast['seconds']:.0f} s): {fast['sent']} sent, "
        f"{fast['decoded']} decoded, {fast['lost']} lost, p99 {fast['p99_ms']:.3f} ms.",
    ]
    if not sustained:
        lines += ["", "Sustained run: not part of this run (`--sustained-minutes 10` adds it)."]
    if sustained:
        lines += ["", f"Sustained: {sustained['seconds'] / 60:.0f} min at 60 Hz "
                      "(legacy, ONNX Runtime, spinning reads, warmed): "
                      f"{sustained['sent']} samples sent, {sustained['decoded']} decoded, {sustained['received']} "
                      f"predictions received by the subscriber, {sustained['lost']} lost; latency p50 "
                      f"{sustained['p50_ms']:.3f} ms, p99 {sustained['p99_ms']:.3f} ms, "
                      f"max {sustained['max_ms']:.3f} ms."]
    return "\n".join(lines + loaded_report(load, cores))


if __name__ == "__main__":
    main()
