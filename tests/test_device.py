"""`--device` and a spec's `device`: checked values, resolution, and the path from each command to d3rlpy's
`create(device=...)` (and `load_learnable`), and from a study to its workers and Ray tasks, tested on the CPU, with
torch's CUDA queries stubbed where a GPU is named."""

from __future__ import annotations

import json
import sys
import types

import pytest
import torch

from sbdata.cli import main
from sbdata.device import DeviceError, check_device, ray_gpus, resolve_device

from .conftest import TINY
from .test_study import TINY_SPEC, write

TINY_FLAGS = ["--plan-scale", "0.15", "--uncalibrated"]


class Reached(Exception):
    """Raised by a spy once d3rlpy received its device: the run goes no further (no GPU work on a CPU machine)."""


@pytest.fixture()
def two_gpus(monkeypatch):
    """torch as it answers on a machine with two CUDA GPUs (nothing is ever run on them)."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)


@pytest.fixture()
def no_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def spy_create(monkeypatch, config_class: str) -> list:
    """Replace d3rlpy's `<config_class>.create` with a spy that records its device and stops the run."""
    import d3rlpy

    seen = []

    def create(self, device=False, enable_ddp=False):
        seen.append(device)
        raise Reached(device)

    monkeypatch.setattr(getattr(d3rlpy.algos, config_class), "create", create)
    return seen


@pytest.mark.parametrize(
    ("value", "checked"), [("cpu", "cpu"), ("cuda", "cuda"), ("cuda:0", "cuda:0"), ("cuda:12", "cuda:12"),
                           ("cuda:01", "cuda:1"), ("auto", "auto")],
)  # fmt: skip
def test_device_values_that_are_accepted(value, checked):
    assert check_device(value) == checked


@pytest.mark.parametrize("value", ["gpu", "cuda:x", "cuda:", "CUDA", "cuda:-1", "cuda:1.0", " cpu", "", "mps", 0, None])
def test_a_bad_device_is_one_line_naming_it(value):
    with pytest.raises(DeviceError, match=f"device must be cpu, cuda, cuda:N or auto, got {value!r}$") as e:
        check_device(value)
    assert "\n" not in str(e.value)


def test_auto_is_the_cpu_without_cuda_and_a_named_gpu_is_an_error(no_gpu):
    assert resolve_device("auto") == "cpu" and resolve_device("cpu") == "cpu"
    for value in ("cuda", "cuda:1"):
        with pytest.raises(DeviceError, match=f"device '{value}': torch .* finds no CUDA GPU here; use cpu or auto"):
            resolve_device(value)


def test_gpus_resolve_to_an_indexed_device(two_gpus):
    """d3rlpy gets cuda:N, never a bare cuda: its checkpoint loader splits the name at ':'."""
    assert resolve_device("auto") == "cuda:0" and resolve_device("cuda") == "cuda:0"
    assert resolve_device("cuda:1") == "cuda:1"
    with pytest.raises(DeviceError, match=r"device 'cuda:2': torch sees 2 CUDA GPU\(s\) here, cuda:0 to cuda:1"):
        resolve_device("cuda:2")


def test_without_cuda_this_machine_really_resolves_auto_to_the_cpu():
    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    assert resolve_device("auto") == "cpu"


def test_sbdata_train_sac_passes_the_device_to_d3rlpy(tiny_env, two_gpus, monkeypatch, tmp_path):
    seen = spy_create(monkeypatch, "SACConfig")
    with pytest.raises(Reached):
        main(["train", "sac", "--run-dir", str(tmp_path / "sac"), *TINY_FLAGS, "--device", "cuda:1"])
    assert seen == ["cuda:1"]
    with pytest.raises(Reached):
        main(["train", "sac", "--run-dir", str(tmp_path / "sac"), *TINY_FLAGS, "--device", "cuda"])
    assert seen[-1] == "cuda:0"
    assert not (tmp_path / "sac").exists(), "the device is checked before the run directory is written"


@pytest.mark.parametrize(("algorithm", "config_class"), [("cql", "CQLConfig"), ("iql", "IQLConfig"),
                                                         ("td3bc", "TD3PlusBCConfig"), ("bc", "BCConfig")])  # fmt: skip
def test_sbdata_train_offline_passes_the_device_to_d3rlpy(
    algorithm, config_class, tiny_datasets, two_gpus, monkeypatch, tmp_path
):
    seen = spy_create(monkeypatch, config_class)
    argv = ["train", algorithm, "--run-dir", str(tmp_path / algorithm), *TINY_FLAGS, "--dataset", "schedule:100"]
    with pytest.raises(Reached):
        main([*argv, "--device", "cuda:1"])
    assert seen == ["cuda:1"]


def test_a_gpu_torch_cannot_see_stops_a_run_before_its_directory_is_written(tiny_datasets, no_gpu, tmp_path, capsys):
    argv = ["train", "bc", "--run-dir", str(tmp_path / "bc"), *TINY_FLAGS, "--dataset", "schedule:100"]
    with pytest.raises(SystemExit) as e:
        main([*argv, "--device", "cuda"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "device 'cuda': torch" in err
    assert not (tmp_path / "bc").exists()


def test_the_cpu_paths_train_and_record_their_device(tiny_datasets, no_gpu, tmp_path, capsys):
    from sbdata.train.offline import OfflineTrainConfig, train_offline

    cfg = OfflineTrainConfig(algorithm="bc", env=TINY, dataset="schedule:100", updates=2, eval_every=2, batch_size=16,
                             hidden_units=(8,))  # fmt: skip
    assert train_offline(cfg, tmp_path / "auto", device="auto")["device"] == "cpu"
    argv = ["train", "bc", "--run-dir", str(tmp_path / "cli"), *TINY_FLAGS, "--dataset", "schedule:100"]
    assert main([*argv, "--updates", "2", "--eval-every", "2", "--batch-size", "16", "--device", "cpu"]) == 0
    assert json.loads((tmp_path / "cli" / "summary.json").read_text())["device"] == "cpu"
    assert "device" not in json.loads((tmp_path / "cli" / "config.json").read_text()), "not part of the run's identity"


def test_a_bad_device_on_the_command_line_is_one_line_naming_it(tmp_path, capsys):
    for argv in (
        ["train", "sac", "--run-dir", str(tmp_path / "r"), "--device", "gpu"],
        ["evaluate", "schedule", "--device", "gpu"],
        ["study", "run", "eval/smoke.toml", "--device", "gpu"],
    ):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        assert "argument --device: device must be cpu, cuda, cuda:N or auto, got 'gpu'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_sbdata_evaluate_loads_a_file_on_the_device(tiny_env, two_gpus, monkeypatch, tmp_path, capsys):
    import d3rlpy

    seen = []

    def load_learnable(fname, device=None):
        seen.append(device)
        raise Reached(device)

    monkeypatch.setattr(d3rlpy, "load_learnable", load_learnable)
    (tmp_path / "agent.d3").write_bytes(b"not reached")
    with pytest.raises(SystemExit):  # the spy's stop is reported as an unloadable file
        main(["evaluate", str(tmp_path / "agent.d3"), *TINY_FLAGS, "--device", "cuda:1"])
    assert seen == ["cuda:1"] and "Reached" in capsys.readouterr().err


def test_a_policy_folder_loads_on_the_device(two_gpus, monkeypatch):
    """The shipped SAC policy folder: its card is checked, then d3rlpy loads the checkpoint on the device."""
    import d3rlpy

    from sbdata.agents import load_agent
    from sbdata.env import make_config
    from sbdata.policies.sac import DEFAULT_SAC, policy_dir

    seen = []

    def load_learnable(fname, device=None):
        seen.append(device)
        raise Reached(device)

    monkeypatch.setattr(d3rlpy, "load_learnable", load_learnable)
    with pytest.raises(Reached):
        load_agent(str(policy_dir() / DEFAULT_SAC), make_config(scenario="sb1-summer"), 53, device="cuda:1")
    assert seen == ["cuda:1"]


def test_a_spec_device_is_checked_and_reaches_the_workers_trainer(tiny_datasets, no_gpu, monkeypatch, tmp_path):
    from sbdata.study import runner
    from sbdata.study.spec import StudySpecError, read_spec
    from sbdata.train import offline

    with pytest.raises(StudySpecError, match="device must be cpu, cuda, cuda:N or auto, got 'gpu'"):
        read_spec(write(tmp_path, 'device = "gpu"\n' + TINY_SPEC))
    spec = read_spec(write(tmp_path, 'device = "cuda:1"\n' + TINY_SPEC))
    assert spec.device == "cuda:1" and read_spec(write(tmp_path, TINY_SPEC, "b.toml")).device == "cpu"
    assert [r.run_id for r in spec.runs()] == [r.run_id for r in read_spec(tmp_path / "b.toml").runs()], "not in ids"
    # a local study on a machine without the GPU it names stops before it writes anything
    with pytest.raises(DeviceError, match="device 'cuda:1'"):
        runner.run_study(tmp_path / "spec.toml", tmp_path / "out", progress=False)
    with pytest.raises(DeviceError, match="device 'cuda'"):  # --device overrides the spec's
        runner.run_study(tmp_path / "b.toml", tmp_path / "out", progress=False, device="cuda")
    assert not (tmp_path / "out").exists()
    # in a worker, the run's trainer gets the device
    seen = []

    def train(cfg, run_dir, progress=False, device="cpu"):
        seen.append(device)
        raise Reached(device)

    monkeypatch.setattr(offline, "train_offline", train)
    bc = next(r for r in spec.runs() if r.algorithm == "bc")
    result = runner._guarded(bc.to_dict(), str(tmp_path / "out"), "cuda:1")
    assert seen == ["cuda:1"] and result["status"] == "failed" and "Reached" in result["error"]


def test_sbdata_study_run_device_stops_a_study_on_a_machine_without_that_gpu(tiny_datasets, no_gpu, tmp_path, capsys):
    spec, out = write(tmp_path, TINY_SPEC), tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        main(["study", "run", str(spec), "--out", str(out), "--quiet", "--device", "cuda"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "device 'cuda': torch" in err and not out.exists()


def fake_ray(monkeypatch, resources: dict) -> list:
    """A Ray whose tasks return at once a failed result naming the device they were sent; the resources each
    task asked for go into the returned list."""
    asked = []

    class Task:
        def __init__(self, fn, resources):
            asked.append(resources)

        def remote(self, run_dict, files, device="cpu"):
            return iter([{"result": {"run": run_dict, "status": "failed", "error": f"trained on {device}"}}])

    ray = types.SimpleNamespace(
        is_initialized=lambda: True,
        cluster_resources=lambda: dict(resources),
        remote=lambda **resources: lambda fn: Task(fn, resources),
        wait=lambda refs, num_returns, timeout: (refs[:1], refs[1:]),
        get=lambda item: item,
        cancel=lambda ref, force: None,
        exceptions=types.SimpleNamespace(RayError=RuntimeError),
    )
    monkeypatch.setitem(sys.modules, "ray", ray)
    return asked


def test_ray_tasks_ask_for_a_gpu_when_a_run_needs_one(tmp_path, monkeypatch):
    assert ray_gpus("cuda:1", 0) == (1, "cuda") and ray_gpus("cuda", 4) == (1, "cuda")
    assert ray_gpus("auto", 2) == (1, "cuda") and ray_gpus("auto", 0) == (0, "cpu") and ray_gpus("cpu", 8) == (0, "cpu")
    from sbdata.study.ray_backend import _slots, execute_ray
    from sbdata.study.spec import RunSpec

    asked = fake_ray(monkeypatch, {"CPU": 4.0, "GPU": 1.0})
    runs = [RunSpec("bc", "bc", "sb1-summer", seed) for seed in (0, 1)]
    for device, gpus, task_device in (("cuda:1", 1, "cuda"), ("auto", 1, "cuda"), ("cpu", 0, "cpu")):
        results = list(execute_ray(runs, tmp_path, 1, None, device))
        assert asked[-1] == {"num_cpus": 1, "num_gpus": gpus, "max_retries": 0}
        assert [(run, r["error"]) for run, r in results] == [(run, f"trained on {task_device}") for run in runs]
    assert _slots({"CPU": 4.0, "GPU": 1.0}, 1, "cuda") == 1 and _slots({"CPU": 4.0, "GPU": 1.0}, 0, "cpu") == 4
    fake_ray(monkeypatch, {"CPU": 4.0})
    with pytest.raises(DeviceError, match="device 'cuda': the Ray cluster has no GPU; use cpu or auto"):
        list(execute_ray(runs, tmp_path, 1, None, "cuda"))


def test_a_ray_task_trains_its_run_on_the_device_it_was_sent(monkeypatch):
    from sbdata.study import ray_backend
    from sbdata.study.spec import RunSpec

    seen = []

    def train_run(run_dict, run_dir, on_checkpoint=None, device="cpu"):
        seen.append(device)
        raise Reached(device)

    monkeypatch.setattr(ray_backend, "train_run", train_run)
    items = list(ray_backend.train_remote(RunSpec("bc", "bc", "sb1-summer", 0).to_dict(), {}, "cuda"))
    assert seen == ["cuda"] and items[-1]["result"]["status"] == "failed" and "Reached" in items[-1]["result"]["error"]


@pytest.fixture()
def bf16_units(monkeypatch):
    def set_units(present: bool) -> None:
        for probe in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"):
            monkeypatch.setattr(torch.cpu, probe, lambda: present, raising=False)

    return set_units


def offline_cfg(**kw):
    from sbdata.train.offline import OfflineTrainConfig

    base = dict(algorithm="bc", env=TINY, dataset="schedule:100", updates=2, eval_every=2, batch_size=16,
                hidden_units=(8,))  # fmt: skip
    return OfflineTrainConfig(**{**base, **kw})


def test_bf16_is_refused_on_a_cpu_without_bfloat16_units(tiny_datasets, bf16_units, tmp_path, capsys):
    from sbdata.train.offline import train_offline

    bf16_units(False)
    with pytest.raises(DeviceError, match="bf16 autocast on cpu, which has no bfloat16 units"):
        train_offline(offline_cfg(bf16=True), tmp_path / "bc")
    argv = ["train", "sac", "--run-dir", str(tmp_path / "sac"), *TINY_FLAGS, "--bf16"]
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and "no bfloat16 units" in capsys.readouterr().err
    assert not (tmp_path / "bc").exists() and not (tmp_path / "sac").exists()
    from sbdata.study.runner import run_study

    spec = write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\nbf16 = true"))
    with pytest.raises(DeviceError, match="no bfloat16 units"):  # a local study: refused before anything is written
        run_study(spec, tmp_path / "study", progress=False)
    assert not (tmp_path / "study").exists()


def test_bf16_runs_the_updates_under_autocast_and_is_part_of_the_run(tiny_datasets, bf16_units, monkeypatch, tmp_path):
    import d3rlpy

    from sbdata.train.offline import train_offline
    from sbdata.train.online import SACTrainConfig, train_sac

    bf16_units(True)
    autocast_in_updates = []
    update = d3rlpy.algos.QLearningAlgoBase.update

    def spy(self, batch):
        autocast_in_updates.append(torch.is_autocast_enabled("cpu"))
        return update(self, batch)

    monkeypatch.setattr(d3rlpy.algos.QLearningAlgoBase, "update", spy)
    summary = train_offline(offline_cfg(bf16=True), tmp_path / "bf16")
    assert autocast_in_updates == [True, True] and summary["bf16"] is True
    assert json.loads((tmp_path / "bf16" / "config.json").read_text())["bf16"] is True
    train_offline(offline_cfg(), tmp_path / "fp32")
    assert autocast_in_updates[2:] == [False, False] and not torch.is_autocast_enabled("cpu")
    assert "bf16" not in json.loads((tmp_path / "fp32" / "config.json").read_text()), "older run directories resume"
    sac = SACTrainConfig(env=TINY, buffer="schedule:100", iterations=1, updates_per_iteration=2, batch_size=16,
                         hidden_units=(8,), eval_every=1, checkpoint_every=1, bf16=True)  # fmt: skip
    assert train_sac(sac, tmp_path / "sac")["bf16"] is True and autocast_in_updates[4:] == [True, True]


def test_a_spec_budget_takes_bf16_and_leaves_the_run_ids_alone_without_it(tiny_datasets, tmp_path):
    from sbdata.study.spec import StudySpecError, read_spec

    plain = {r.run_id for r in read_spec(write(tmp_path, TINY_SPEC, "a.toml")).runs()}
    off = {r.run_id for r in read_spec(write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\nbf16 = false"))).runs()}
    on = read_spec(write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\nbf16 = true"), "b.toml")).runs()
    assert off == plain and not ({r.run_id for r in on} & plain)
    assert all(r.train_config().bf16 for r in on)
    with pytest.raises(StudySpecError, match="bf16 must be true or false, got 1"):
        read_spec(write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\nbf16 = 1"), "c.toml"))


def test_compile_wraps_the_gradient_functions_on_the_cpu_and_asks_d3rlpy_on_a_gpu(
    tiny_datasets, monkeypatch, tmp_path, two_gpus
):
    """--compile: on the CPU, torch.compile of the functions d3rlpy compiles on a GPU (stubbed here: compiling
    takes seconds); on a GPU, d3rlpy's own compile_graph at create(). Part of the run only when on."""
    import d3rlpy

    from sbdata.device import compile_updates
    from sbdata.study.spec import read_spec
    from sbdata.train.offline import train_offline
    from sbdata.train.online import SACTrainConfig, train_sac

    compiled = []

    def fake_compile(fn, **kw):
        compiled.append(fn.__name__)
        return fn

    monkeypatch.setattr(torch, "compile", fake_compile)
    summary = train_offline(offline_cfg(compile=True), tmp_path / "bc", device="cpu")
    assert compiled == ["compute_imitator_grad"] and summary["compile"] is True
    assert json.loads((tmp_path / "bc" / "config.json").read_text())["compile"] is True
    sac = SACTrainConfig(env=TINY, buffer="schedule:100", iterations=1, updates_per_iteration=2, batch_size=16,
                         hidden_units=(8,), eval_every=1, checkpoint_every=1, compile=True)  # fmt: skip
    train_sac(sac, tmp_path / "sac", device="cpu")
    assert compiled[1:] == ["compute_critic_grad", "compute_actor_grad"]
    train_offline(offline_cfg(), tmp_path / "plain", device="cpu")
    assert len(compiled) == 3 and "compile" not in json.loads((tmp_path / "plain" / "config.json").read_text())

    graphs = []
    create = d3rlpy.algos.SACConfig.create

    def spy(self, device=False, enable_ddp=False):
        graphs.append((device, self.compile_graph))
        raise Reached(device)

    monkeypatch.setattr(d3rlpy.algos.SACConfig, "create", spy)
    for flags, expected in ((["--device", "cuda:1", "--compile"], ("cuda:1", True)),
                            (["--device", "cuda:1"], ("cuda:1", False))):  # fmt: skip
        with pytest.raises(Reached):
            main(["train", "sac", "--run-dir", str(tmp_path / "gpu"), *TINY_FLAGS, *flags])
        assert graphs[-1] == expected
    monkeypatch.setattr(d3rlpy.algos.SACConfig, "create", create)
    assert compile_updates(object(), "cuda:0") == [] and len(compiled) == 3, "on a GPU, d3rlpy compiles"
    plain = {r.run_id for r in read_spec(write(tmp_path, TINY_SPEC, "a.toml")).runs()}
    on = read_spec(write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\ncompile = true"), "b.toml")).runs()
    off = read_spec(write(tmp_path, TINY_SPEC.replace("[budget]", "[budget]\ncompile = false"), "c.toml")).runs()
    assert {r.run_id for r in off} == plain and not ({r.run_id for r in on} & plain)
    assert all(r.train_config().compile for r in on)
