"""Any agent as a batched policy, for `sbdata evaluate`: rule policies, d3rlpy and SB3 files, policy
folders and Python callables.

`load_agent(spec, config)` reads what `spec` names and returns an `Agent` whose `act(obs (B, F))`
gives actions (B, 2), checked: the right shape, finite, within [-1, 1]. A spec is
- a built-in policy name (`schedule`, `min-action`, `random`, `sac`, ...; `sbdata.policies.POLICIES`);
  `random` and `sac-stochastic` sample (seeded, so reproducibly), every other agent is deterministic;
- a d3rlpy file (`*.d3`, `algo.save(...)`), run with its deterministic `predict`;
- a stable-baselines3 file (`*.zip`, `model.save(...)`), run with `predict(obs, deterministic=True)`;
- a policy folder (`policies/<name>/` with a `card.json`, or just its name), checked against its card;
- `module:callable` or `path/to/file.py:callable`: a function from one observation (F,) float32 to one
  action (2,) in [-1, 1].
d3rlpy and SB3 files are pickles: load only files you trust.
"""

from __future__ import annotations

import importlib
import importlib.util
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sbdata.env import ACTION_TOLERANCE, EnvConfig
from sbdata.policies import POLICIES
from sbdata.policies.sac import PolicyError, load_checkpoint, policy_dir, read_card, sha256_file


class AgentError(ValueError):
    """A spec that names no agent, a file that is not a policy, or an agent whose actions are unusable."""


@dataclass
class Agent:
    """A loaded agent: `act(obs (B, F) float32, t_utc (B,)) -> actions (B, 2)`, and where it came from.

    `t_utc` is the env clock (the previous step's `info["time_utc"]`); only the rule policies read it."""

    spec: str
    kind: str  # rule, d3rlpy, sb3, policy-dir or callable
    name: str
    path: str | None
    sha256: str | None
    act: Callable[[np.ndarray], np.ndarray]


def checked_actions(agent: str, actions, batch: int, step: int) -> np.ndarray:
    """`actions` as a (batch, 2) float64 array; `AgentError` naming the agent and the step otherwise."""
    try:
        a = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        raise AgentError(f"agent {agent} returned something that is not an array at step {step}: {exc}") from exc
    if a.dtype.kind not in "fiu":
        raise AgentError(f"agent {agent} returned actions of dtype {a.dtype} at step {step}; they must be real numbers")
    if a.shape != (batch, 2):
        raise AgentError(f"agent {agent} returned actions of shape {a.shape} at step {step}; expected ({batch}, 2)")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise AgentError(f"agent {agent} returned non-finite actions at step {step}: {a[~np.isfinite(a).all(1)][0]}")
    if (np.abs(a) > 1.0 + ACTION_TOLERANCE).any():
        row = a[(np.abs(a) > 1.0 + ACTION_TOLERANCE).any(1)][0]
        raise AgentError(f"agent {agent} returned action {row.tolist()} at step {step}, outside [-1, 1]")
    return a


def _check_observation_shape(agent: str, expected: tuple, got: int, config: EnvConfig) -> None:
    if tuple(expected) != (got,):
        hint = " (61 features: pass --observation fourier)" if tuple(expected) == (61,) else ""
        raise AgentError(
            f"agent {agent} takes observations of shape {tuple(expected)}{hint}; the {config.observation!r} "
            f"observations of {config.scenario} have shape ({got},)"
        )


def load_agent(
    spec: str, config: EnvConfig, n_features: int, setpoints: tuple[float, float] | None = None, device: str = "cpu"
) -> Agent:
    """The agent `spec` names (see the module docstring), checked against `n_features` observations;
    `setpoints` (water, air K) are the "constant" policy's, and only its. A .d3 or .zip file's or a policy
    folder's networks run on torch `device` (a resolved one: `sbdata.device.resolve_device`); the built-in
    policies on the CPU, as their datasets were recorded."""
    path = Path(spec)
    if spec == "constant" and (setpoints is None or None in setpoints):
        raise AgentError("policy 'constant' needs both of its setpoints: --water K --air K")
    if spec != "constant" and setpoints is not None:
        raise AgentError(f"--water / --air are the setpoints of the 'constant' policy only, not of {spec!r}")
    if spec in POLICIES:
        return _rule(spec, config, setpoints)
    if path.suffix == ".d3":
        return _d3rlpy(spec, _existing(path), config, n_features, device)
    if path.suffix == ".zip":
        return _sb3(spec, _existing(path), config, n_features, device)
    if path.is_dir() or (policy_dir() / spec / "card.json").is_file():
        return _policy_dir(spec, path if path.is_dir() else policy_dir() / spec, config, n_features, device)
    if ":" in spec:
        return _callable(spec)
    if path.exists():
        raise AgentError(
            f"{spec} is not a policy file sbdata can load: give a d3rlpy .d3 file, an SB3 .zip, a policy folder "
            "with a card.json, or module:callable"
        )
    raise AgentError(
        f"no agent {spec!r}: give a built-in policy ({', '.join(POLICIES)}), a .d3 or .zip file, a policy folder, "
        "or module:callable"
    )


def _existing(path: Path) -> Path:
    if not path.is_file():
        raise AgentError(f"policy file {path} does not exist")
    return path


def _rule(name: str, config: EnvConfig, setpoints: tuple[float, float] | None = None) -> Agent:
    """A built-in policy; the SAC ones carry their checkpoint's path and sha256 (from its card), and
    "constant" its setpoints in its spec and name (so that two constants are two agents)."""
    from sbdata.policies.sac import DEFAULT_SAC
    from sbdata.provenance import rule_policy

    if name.startswith("sac"):
        card, checkpoint = read_card(DEFAULT_SAC)
        return Agent(name, "policy-dir", name, str(checkpoint), card["sha256"], rule_policy(name, config))
    if setpoints is not None:
        try:
            act = rule_policy(name, config, setpoints=setpoints)
        except ValueError as exc:
            raise AgentError(str(exc)) from exc
        water, air = float(setpoints[0]), float(setpoints[1])  # repr: every digit, so close pairs stay apart
        return Agent(
            f"constant --water {water!r} --air {air!r}", "rule", f"constant-{water!r}-{air!r}", None, None, act
        )
    return Agent(spec=name, kind="rule", name=name, path=None, sha256=None, act=rule_policy(name, config))


def _d3rlpy(spec: str, path: Path, config: EnvConfig, n_features: int, device: str = "cpu") -> Agent:
    from sbdata.d3rlpy_support import import_d3rlpy

    d3rlpy = import_d3rlpy()
    try:
        algo = d3rlpy.load_learnable(str(path), device=device)
    except Exception as exc:  # a pickle that is not a d3rlpy learnable can fail in many ways
        raise AgentError(f"{path} is not a d3rlpy policy file ({type(exc).__name__}: {exc})") from exc
    if not hasattr(algo, "predict") or algo.impl is None:
        raise AgentError(f"{path} holds a d3rlpy object without a built policy")
    _check_observation_shape(str(path), algo.impl.observation_shape, n_features, config)
    if algo.impl.action_size != 2:
        raise AgentError(f"d3rlpy policy {path} has {algo.impl.action_size} actions; SB1 takes 2")
    return Agent(
        spec=spec,
        kind="d3rlpy",
        name=path.stem,
        path=str(path),
        sha256=sha256_file(path),
        act=lambda obs, t_utc: algo.predict(np.asarray(obs, np.float32)),
    )


def _sb3(spec: str, path: Path, config: EnvConfig, n_features: int, device: str = "cpu") -> Agent:
    from sbdata.d3rlpy_support import import_gym_quietly

    import_gym_quietly()  # stable-baselines3 imports gym 0.26 when it is installed
    try:
        from stable_baselines3.common.save_util import load_from_zip_file
    except ImportError as exc:
        raise AgentError(f"{path} looks like a stable-baselines3 file: pip install 'sbdata[sb3]'") from exc
    if not zipfile.is_zipfile(path):
        raise AgentError(f"{path} is not a stable-baselines3 file (not a zip archive)")
    try:
        data, params, _ = load_from_zip_file(path, device=device)
        policy_class = data["policy_class"]
        policy = policy_class(
            observation_space=data["observation_space"],
            action_space=data["action_space"],
            lr_schedule=lambda _: 0.0,
            **data.get("policy_kwargs", {}),
        )
        policy.load_state_dict(params["policy"])
        policy.to(device)
    except Exception as exc:  # a zip that is not an SB3 model can fail in many ways
        raise AgentError(f"{path} is not a stable-baselines3 model file ({type(exc).__name__}: {exc})") from exc
    policy.set_training_mode(False)
    _check_observation_shape(str(path), policy.observation_space.shape, n_features, config)
    if tuple(policy.action_space.shape) != (2,):
        raise AgentError(
            f"stable-baselines3 policy {path} has actions of shape {policy.action_space.shape}; SB1 takes (2,)"
        )
    return Agent(
        spec=spec,
        kind="sb3",
        name=path.stem,
        path=str(path),
        sha256=sha256_file(path),
        act=lambda obs, t_utc: policy.predict(np.asarray(obs, np.float32), deterministic=True)[0],
    )


def _policy_dir(spec: str, folder: Path, config: EnvConfig, n_features: int, device: str = "cpu") -> Agent:
    try:
        card, checkpoint = read_card(folder)
        algo = load_checkpoint(folder, device)
    except PolicyError as exc:
        raise AgentError(str(exc)) from exc
    _check_observation_shape(str(folder), algo.impl.observation_shape, n_features, config)
    return Agent(
        spec=spec,
        kind="policy-dir",
        name=folder.name,
        path=str(checkpoint),
        sha256=card["sha256"],
        act=lambda obs, t_utc: algo.predict(np.asarray(obs, np.float32)),
    )


def _callable(spec: str) -> Agent:
    target, _, attr = spec.rpartition(":")
    try:
        if target.endswith(".py"):
            file = Path(target)
            if not file.is_file():
                raise AgentError(f"agent file {file} does not exist")
            module_spec = importlib.util.spec_from_file_location(file.stem, file)
            module = importlib.util.module_from_spec(module_spec)
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(target)
    except AgentError:
        raise
    except Exception as exc:  # importing user code can raise anything
        raise AgentError(f"cannot import {target!r} for agent {spec!r}: {type(exc).__name__}: {exc}") from exc
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise AgentError(f"{target!r} has no callable {attr!r}")
    sha = sha256_file(Path(module.__file__)) if getattr(module, "__file__", None) else None

    def act(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        out = []
        for o in np.asarray(obs, np.float32):
            try:
                out.append(np.asarray(fn(o)))
            except Exception as exc:  # the user's function failed: say where
                raise AgentError(
                    f"agent {spec} raised {type(exc).__name__} on an observation of shape {o.shape}: {exc}"
                ) from exc
            if out[-1].shape != (2,):
                raise AgentError(f"agent {spec} returned an action of shape {out[-1].shape}; expected (2,)")
        return np.stack(out)

    return Agent(spec=spec, kind="callable", name=attr, path=getattr(module, "__file__", None), sha256=sha, act=act)
