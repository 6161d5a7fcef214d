"""Thread pools of the compute libraries, pinned for the real-time path (`stream`, `robot`).

One sample at a time leaves nothing to split across threads: extra ones only hand work off and
wait for each other, and when other processes hold the cores a thread waits for its turn at
every operator. Measured on a loaded 2-core machine replaying 600 samples (PyTorch runtime):
the default pools gave p99 85-104 ms and stalls of 2.9-4.0 s; one thread, p99 2.4-3 ms.

Importing this module imports nothing heavy: :func:`pin_threads` sets the OpenMP / BLAS
variables first, so libraries loaded after it (NumPy's BLAS among them) start with ``n``.
"""

from __future__ import annotations

import logging
import os
import sys

from imureach.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_THREADS = 1
MAX_THREADS = 256
# read by OpenMP, OpenBLAS, MKL, BLIS and Accelerate when they load
ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
            "VECLIB_MAXIMUM_THREADS")


def add_threads_option(parser) -> None:
    """``--threads N`` of the real-time commands."""
    parser.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                        help=f"threads of PyTorch, ONNX Runtime and BLAS (default {DEFAULT_THREADS}: more only add "
                             "latency and stalls on a busy machine)")


def check_threads(threads: int, where: str = "--threads") -> int:
    """``threads`` if it is a usable pool size; else an InputError naming the bound."""
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
        raise InputError(f"{where} {threads!r}: expected a whole number of threads from 1 to {MAX_THREADS} "
                         f"(default {DEFAULT_THREADS}: one sample at a time gains nothing from more)")
    return threads


def pin_threads(threads: int = DEFAULT_THREADS) -> dict[str, int]:
    """Every compute thread pool of this process to ``threads``; returns what PyTorch now uses.

    PyTorch's inter-op pool can be sized once per process, before it first runs: if it was
    sized already, it is left as it is (logged). ONNX Runtime sessions take their counts from
    :func:`onnx_session_options`.
    """
    check_threads(threads)
    for name in ENV_VARS:
        os.environ[name] = str(threads)  # for libraries not loaded yet
    import torch

    torch.set_num_threads(threads)
    _set_interop_threads(torch, threads)
    _limit_loaded_blas(threads)
    return {"torch_intra_op": torch.get_num_threads(), "torch_inter_op": torch.get_num_interop_threads()}


def _set_interop_threads(torch, threads: int) -> None:
    if torch.get_num_interop_threads() == threads:
        return
    try:
        torch.set_num_interop_threads(threads)
    except RuntimeError:  # sized or started already in this process
        log.warning("PyTorch's inter-op pool already has %d threads; left as it is",
                    torch.get_num_interop_threads())


def _limit_loaded_blas(threads: int) -> None:
    """BLAS libraries loaded before the variables were set (NumPy's), through threadpoolctl when installed."""
    if "numpy" not in sys.modules:
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(limits=threads)


def onnx_session_options(threads: int | None = DEFAULT_THREADS):
    """ONNX Runtime session options with ``threads`` intra- and inter-op threads, operators run
    in sequence; ``None``: ONNX Runtime's own defaults (a thread per core)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    if threads is not None:
        check_threads(threads, "ONNX Runtime threads")
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = threads
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return options
