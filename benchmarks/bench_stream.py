"""The real-time path, measured: latency per sample through the pseudo-terminal with PyTorch and
with ONNX Runtime, a sustained 60 Hz run counting lost samples, and the highest rate kept up with.

The device runs in its own process on the second core; the streaming loop (decoder, predictor,
ZeroMQ publisher) on the first core alone; a subscriber in the device's process receives every
message, so "lost" covers the whole chain. Latency is independent of the weights, so by default
the models are the default architectures, untrained (pass --model to use a trained checkpoint).

    python benchmarks/bench_stream.py [--seconds 60] [--sustained-minutes 10] [--model CKPT]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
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
from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.models.wrist import WristMLP, WristModelConfig
from imureach.stream.device import DeviceConfig, SimulatedDevice
from imureach.stream.pipeline import Pipeline, PipelineConfig
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import ZmqSink
from imureach.stream.sources import SerialConfig, SerialSource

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


def device_process(link: str, protocol: str, rate_hz: float, seconds: float, ready, result) -> None:
    """Child: the simulated device at ``rate_hz`` for ``seconds``, and a subscriber counting messages."""
    os.sched_setaffinity(0, {1 % os.cpu_count()})
    from imureach.stream.listen import Listener

    listener, received = Listener(ADDRESS), [0]

    def count() -> None:
        for _ in listener.messages(timeout_s=5.0):
            received[0] += 1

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
    return {"runtime": runtime, "poll": poll + (", warm" if warm and poll == "spin" else ""), "rate_hz": rate_hz, "seconds": seconds, "p50_ms": np.percentile(steady, 50),
            "p99_ms": np.percentile(steady, 99), "max_ms": steady.max(), "compute_p50_ms": np.median(computes) * 1000,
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each latency run")
    parser.add_argument("--sustained-minutes", type=float, default=10.0, help="length of the sustained run (0: skip)")
    parser.add_argument("--model", type=Path, help="a trained target checkpoint (exported); default: untrained")
    args = parser.parse_args()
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
    write_section("stream", "python benchmarks/bench_stream.py", report(runs, rates, fast, sustained))


def report(runs: list[dict], rates: dict, fast: dict, sustained: dict | None) -> str:
    torch_run, onnx_run, torch_spin, onnx_spin, onnx_warm = runs
    rows = "\n".join(
        f"| {r['runtime']} | {r['poll']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} | {r['compute_p50_ms']:.3f} | "
        f"{r['sent']} | {r['decoded']} | {r['received']} | {r['lost']} |" for r in runs)
    lines = [
        "Latency per sample from the frame's last byte read to its prediction published (wrist MLP on every sample, "
        f"LSTM-Pos on every sample once a window is full), legacy protocol through the pseudo-terminal at 60 Hz, "
        f"{torch_run['seconds']:.0f} s per runtime, the streaming loop alone on one core:",
        "",
        "| runtime | port read | p50 ms | p99 ms | max ms | model time p50 ms | sent | decoded | received by subscriber | lost |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        rows,
        "",
        f"ONNX Runtime / PyTorch, same run: p50 {onnx_run['p50_ms'] / torch_run['p50_ms']:.2f}, "
        f"p99 {onnx_run['p99_ms'] / torch_run['p99_ms']:.2f}; spinning / blocking reads with ONNX Runtime: p50 "
        f"{onnx_spin['p50_ms'] / onnx_run['p50_ms']:.2f}, p99 {onnx_spin['p99_ms'] / onnx_run['p99_ms']:.2f}; "
        f"warming the models 2.5 ms before each sample is due / not: p50 {onnx_warm['p50_ms'] / onnx_spin['p50_ms']:.2f}, "
        f"p99 {onnx_warm['p99_ms'] / onnx_spin['p99_ms']:.2f}. "
        "A blocking read lets the core sleep for most of each 16.7 ms period, and the next sample then finds "
        "caches and clocks cold: the same inference costs several times what it costs back to back.",
        "",
        f"Highest rate the loop keeps up with (samples back to back, one core): PyTorch {rates['torch']:.0f} /s, "
        f"ONNX Runtime {rates['onnx']:.0f} /s (ratio {rates['onnx'] / rates['torch']:.2f}). Through the pty at "
        f"{fast['rate_hz']:.0f} Hz (framed, ONNX Runtime, {fast['seconds']:.0f} s): {fast['sent']} sent, "
        f"{fast['decoded']} decoded, {fast['lost']} lost, p99 {fast['p99_ms']:.3f} ms.",
    ]
    if sustained:
        lines += ["", f"Sustained: {sustained['seconds'] / 60:.0f} min at 60 Hz (legacy, ONNX Runtime, spinning reads, warmed): "
                      f"{sustained['sent']} samples sent, {sustained['decoded']} decoded, {sustained['received']} "
                      f"predictions received by the subscriber, {sustained['lost']} lost; latency p50 "
                      f"{sustained['p50_ms']:.3f} ms, p99 {sustained['p99_ms']:.3f} ms, max {sustained['max_ms']:.3f} ms."]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
