"""The torch device a trainer or an evaluation runs on: `--device` of `sbdata train`, `sbdata evaluate` and
`sbdata study run`, and a study spec's `device`.

cpu; cuda (the first GPU); cuda:N; or auto (the first GPU when torch sees one, else the CPU). A value is checked
where it is read (`check_device`: an error naming it) and resolved where a run starts (`resolve_device`), so a
spec written on a laptop can run on a GPU machine. d3rlpy gets "cpu" or "cuda:N", never a bare "cuda": its
checkpoint loader maps storages by splitting the device name at ":" and fails on one without an index.

The device is not part of a run's identity (its config.json, a study's run ids): a run started on the CPU may be
resumed on a GPU and the other way round; its summary records the device of the process that finished it.
Numbers from a GPU are not bit-identical to the CPU's (other kernels, other reduction orders).

This module sits outside `sbdata.train` and imports torch only inside its functions: `sbdata evaluate` and the
study commands read `--device` without loading the trainers (`tests/test_layout.py`).
"""

from __future__ import annotations

import argparse
import re

DEVICES = "cpu, cuda, cuda:N or auto"
_CUDA_INDEX = re.compile(r"cuda:([0-9]+)")
DEVICE_HELP = (
    "torch device: cpu (the default), cuda (the first GPU), cuda:N, or auto (a GPU when torch finds one, else "
    "the CPU); not part of a run's identity, so a run resumes on any device"
)


class DeviceError(ValueError):
    """A device value that is not one of `DEVICES`, or a GPU that torch cannot see; the message names it."""


def check_device(value) -> str:
    """`value` if it is one of `DEVICES` (cuda:N with its index written plainly: cuda:01 is cuda:1)."""
    if isinstance(value, str):
        if value in ("cpu", "cuda", "auto"):
            return value
        match = _CUDA_INDEX.fullmatch(value)
        if match:
            return f"cuda:{int(match.group(1))}"
    raise DeviceError(f"device must be {DEVICES}, got {value!r}")


def wants_gpu(value: str) -> bool:
    """Whether a checked device value names a GPU (auto does not: it takes one only where it finds one)."""
    return check_device(value).startswith("cuda")


def resolve_device(value: str) -> str:
    """The torch device for `value`: "cpu" or "cuda:N". A GPU that torch cannot see is a `DeviceError`."""
    value = check_device(value)
    if value == "cpu":
        return "cpu"
    import torch

    available = torch.cuda.is_available()
    if value == "auto":
        return "cuda:0" if available else "cpu"
    index = 0 if value == "cuda" else int(value.split(":")[1])
    if not available:
        build = "a CPU-only build" if torch.version.cuda is None else f"built for CUDA {torch.version.cuda}"
        raise DeviceError(
            f"device {value!r}: torch {torch.__version__} ({build}) finds no CUDA GPU here; use cpu or auto"
        )
    count = torch.cuda.device_count()
    if index >= count:
        raise DeviceError(f"device {value!r}: torch sees {count} CUDA GPU(s) here, cuda:0 to cuda:{count - 1}")
    return f"cuda:{index}"


def describe(device: str) -> str:
    """A resolved device with the GPU's name, for a run's summary: "cpu", or e.g. "cuda:0 (NVIDIA H100 80GB HBM3)"."""
    if not device.startswith("cuda"):
        return device
    import torch

    return f"{device} ({torch.cuda.get_device_name(int(device.split(':')[1]))})"


def device_argument(text: str) -> str:
    """argparse type of `--device`: the checked value, or the one-line error naming it."""
    try:
        return check_device(text)
    except DeviceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def ray_gpus(device: str, cluster_gpus: float) -> tuple[int, str]:
    """What a Ray task of a run on `device` asks for, and the device it trains on: one GPU and "cuda" (the GPU Ray
    assigns the task, which it sees as its first) for cuda or cuda:N, and for auto on a cluster with GPUs
    (`cluster_gpus`, Ray's count); no GPU and the CPU otherwise."""
    device = check_device(device)
    if wants_gpu(device) or (device == "auto" and cluster_gpus > 0):
        return 1, "cuda"
    return 0, "cpu"


def bf16_units(device: str) -> bool:
    """Whether `device` (a resolved one) multiplies in bfloat16 natively: a CPU with AVX-512 BF16 or AMX tiles, or
    a GPU that torch says supports bfloat16."""
    import torch

    if device.startswith("cuda"):
        return bool(torch.cuda.is_bf16_supported())
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)


def check_bf16(device: str) -> None:
    """Refuse bf16 autocast on a device without bfloat16 units, where it is an order of magnitude slower (4.1 SAC
    updates/s against 51.2 in float32 on an AVX2 EPYC, issue 36)."""
    if not bf16_units(device):
        raise DeviceError(
            f"bf16 autocast on {describe(device)}, which has no bfloat16 units (AVX-512 BF16, AMX, or a GPU with "
            "bf16): it would run an order of magnitude slower than float32; train without bf16"
        )


def autocast(device: str, bf16: bool):
    """The context the updates run in: bfloat16 autocast on `device` (a resolved one) when `bf16`, else nothing."""
    import contextlib

    if not bf16:
        return contextlib.nullcontext()
    import torch

    return torch.autocast("cuda" if device.startswith("cuda") else "cpu", dtype=torch.bfloat16)


GRAD_FUNCTIONS = ("compute_critic_grad", "compute_actor_grad", "compute_imitator_grad")  # d3rlpy's compiled ones


def compiled_graph(device: str, compile: bool) -> bool:
    """d3rlpy's `compile_graph` for a run: torch.compile with CUDA graphs, which d3rlpy applies on a GPU only."""
    return compile and device.startswith("cuda")


def compile_updates(algo, device: str) -> list[str]:
    """On the CPU, torch.compile a built d3rlpy algorithm's gradient functions, the ones its `compile_graph` compiles
    (and captures in CUDA graphs) on a GPU, where `compiled_graph` asks d3rlpy instead; returns their names."""
    if device.startswith("cuda"):
        return []
    import torch

    impl, done = algo.impl, []
    for name in GRAD_FUNCTIONS:
        if hasattr(impl, f"_{name}") and hasattr(impl, name):
            setattr(impl, f"_{name}", torch.compile(getattr(impl, name)))
            done.append(name)
    return done
