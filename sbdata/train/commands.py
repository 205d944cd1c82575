"""`sbdata train sac|cql|iql|td3bc|bc`: the d3rlpy trainers from the command line."""

from __future__ import annotations

import argparse
import json

from sbdata.argtypes import HelpFormatter, number, positive_int, seed
from sbdata.commands.env_args import add_env_arguments
from sbdata.device import DEVICE_HELP, device_argument
from sbdata.methods import ALGORITHMS
from sbdata.train.offline import OfflineTrainConfig, train_offline
from sbdata.train.online import SACTrainConfig, train_sac


def _env_keywords(args: argparse.Namespace) -> dict:
    env = {}
    if args.fidelity != "zone":
        env["fidelity"] = args.fidelity
    if args.physics is not None:
        env["physics"] = args.physics
    if args.uncalibrated:
        env["calibrated"] = False
    if args.reset is not None:
        env["reset"] = args.reset
    if args.plan_scale is not None:
        env["plan_scale"] = args.plan_scale
    if args.weather is not None:
        env["weather_csv"] = args.weather
    if args.zone_modes is not None:
        env["zone_modes"] = args.zone_modes
    if args.zone_model is not None:
        env["zone_model"] = args.zone_model
    if args.observation != "sbsim":
        env["observation"] = args.observation
    if args.reward_weights:
        env["reward_weights"] = list(args.reward_weights)
    if args.reward_weights_unoccupied:
        env["reward_weights_unoccupied"] = list(args.reward_weights_unoccupied)
    if args.water_bounds:
        env["water_bounds_k"] = list(args.water_bounds)
    if args.air_bounds:
        env["air_bounds_k"] = list(args.air_bounds)
    return env


def add_parser(commands) -> None:
    tr = commands.add_parser("train", help="train SAC online from a buffer mix, or CQL/IQL/TD3+BC/BC offline")
    tr.set_defaults(run=run)
    sub = tr.add_subparsers(dest="algorithm", metavar="ALGORITHM", required=True)
    for name in ("sac", *ALGORITHMS):
        p = sub.add_parser(name, help=f"train {name.upper()}", formatter_class=HelpFormatter)
        p.add_argument("--run-dir", required=True, help="run directory (config, metrics.jsonl, checkpoints, summary)")
        add_env_arguments(p)
        p.add_argument("--observation", default="sbsim", choices=("sbsim", "fourier"))
        p.add_argument(
            "--reward-weights", nargs=3, type=number, metavar=("W_P", "W_E", "W_C"), help="productivity, cost, carbon"
        )
        p.add_argument(
            "--reward-weights-unoccupied",
            nargs=3,
            type=number,
            metavar=("W_P", "W_E", "W_C"),
            help="time-adaptive weights for the steps with nobody in the building",
        )
        p.add_argument("--gamma", type=number, default=0.99)
        p.add_argument(
            "--stop-when-converged",
            action="store_true",
            help="stop before the budget once the last 5 evaluations are within 0.2%% and not falling",
        )
        p.add_argument(
            "--env-discount", choices=("coupled", "ignore"), default="coupled" if name == "sac" else "ignore"
        )
        p.add_argument("--seed", type=seed, default=0, help="seed of every random draw (0 to 2**32 - 1)")
        p.add_argument("--batch-size", type=positive_int, default=256)
        p.add_argument("--device", type=device_argument, default="cpu", help=DEVICE_HELP)
        p.add_argument(
            "--bf16",
            action="store_true",
            help="run the updates under bfloat16 autocast (refused where the device has no bfloat16 units; on the "
            "CPU it moved SAC's converged cost far above float32's: eval/REPORT.md)",
        )
        p.add_argument(
            "--compile",
            action="store_true",
            help="torch.compile the updates (d3rlpy's compile_graph on a GPU); its converged costs are unmeasured: "
            "eval/REPORT.md",
        )
        p.add_argument("--eval-every", type=positive_int, default=5 if name == "sac" else 1000)
        if name == "sac":
            p.add_argument(
                "--buffer", default="schedule:1440", help="initial buffer, e.g. schedule:1440,min-action:2880 or empty"
            )
            p.add_argument("--iterations", type=positive_int, default=200)
            p.add_argument("--updates-per-iteration", type=positive_int, default=200)
            p.add_argument("--checkpoint-every", type=positive_int, default=10)
            p.add_argument(
                "--publish",
                metavar="NAME",
                help="copy the final policy with a policy card to NAME in the policy folder ($SBDATA_POLICIES, "
                "else the repository's policies/, or the installed package's copy of it in a wheel install)",
            )
        else:
            p.add_argument("--dataset", default="schedule:0.5,random:0.5", help="dataset mix by fractions or counts")
            p.add_argument("--total", type=positive_int, default=50_000, help="transitions for a fraction mix")
            p.add_argument("--updates", type=positive_int, default=10_000)


def run(args: argparse.Namespace) -> int:
    env = _env_keywords(args)
    common = dict(
        scenario=args.scenario,
        stop_when_converged=args.stop_when_converged,
        env=env,
        gamma=args.gamma,
        env_discount=args.env_discount,
        seed=args.seed,
        batch_size=args.batch_size,
        eval_every=args.eval_every,
        bf16=args.bf16,
        compile=args.compile,
    )
    if args.algorithm == "sac":
        cfg = SACTrainConfig(
            buffer=args.buffer,
            iterations=args.iterations,
            updates_per_iteration=args.updates_per_iteration,
            checkpoint_every=args.checkpoint_every,
            **common,
        )
        summary = train_sac(cfg, args.run_dir, progress=True, device=args.device)
        if args.publish:
            from sbdata.policies.sac import publish

            print(f"policy card: {publish(args.run_dir, args.publish)}")
    else:
        cfg = OfflineTrainConfig(
            algorithm=args.algorithm, dataset=args.dataset, total_transitions=args.total, updates=args.updates, **common
        )
        summary = train_offline(cfg, args.run_dir, progress=True, device=args.device)
    print(json.dumps(summary, indent=2))
    return 0
