"""The machine a run or a benchmark ran on, for its record: CPU model and the instruction set torch uses."""

from __future__ import annotations

import platform

import numpy as np


def cpu_model() -> str:
    """The CPU's model name ("AMD EPYC", "Intel(R) Xeon(R) ..."), from /proc/cpuinfo on Linux."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """The machine a run finished on. Torch's CPU kernels differ by instruction set (AVX2, AVX-512), so
    the same seed gives bit-identical runs only on machines of the same `torch_cpu_capability`."""
    import torch

    return {
        "cpu": cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch": torch.__version__,
        "numpy": np.__version__,
    }
