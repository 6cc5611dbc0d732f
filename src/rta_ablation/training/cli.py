"""The `train` and `evaluate` subcommands of `rta-ablate`."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import yaml

from rta_ablation.commands import add_import_option, command_help
from rta_ablation.envs.registration import ENV_IDS
from rta_ablation.envs.variants import TASK_VARIANTS
from rta_ablation.rows import ACTION_MODES, rows_to_csv
from rta_ablation.rta.designs import PROFILES
from rta_ablation.training.config import (
    ALGORITHMS,
    NoiseConfig,
    RunConfig,
    check_noise_names,
    parse_noise,
)
from rta_ablation.training.configurations import CONFIGURATIONS
from rta_ablation.training.evaluation import summarize
from rta_ablation.training.factory import rta_choices
from rta_ablation.training.resolve import RunSpec
from rta_ablation.training.run import (
    FINAL_EVAL_FILE,
    NOISE_EVAL_FILE,
    RunExistsError,
    evaluate_run,
    train,
)
from rta_ablation.training.run_folder import load_run_config
from rta_ablation.training.schema import TrainingConfigError, to_dict
from rta_ablation.user_code import REFERENCE_FORM, import_modules


def register(subparsers: Any) -> None:
    """Add the `train` and `evaluate` subcommands to an argparse subparsers object."""
    tr = subparsers.add_parser(
        "train",
        help=command_help("train"),
        description="Train one run and write its folder (config, provenance, evaluation "
        "rows, model, TensorBoard log) atomically under --out. The training keeps a "
        "checkpoint every checkpoint_every steps (default 100000; --set checkpoint_every=0 "
        "for none): the same command run again after an interruption resumes from it.",
    )
    tr.add_argument(
        "--env",
        required=True,
        help=f"one of {', '.join(ENV_IDS)}, a registered Gymnasium id or an env factory "
        f"{REFERENCE_FORM}",
    )
    tr.add_argument("--algo", required=True, help=f"one of {', '.join(ALGORITHMS)}")
    tr.add_argument(
        "--rta",
        default="none",
        help=f"one of {', '.join(rta_choices())}, a filter registered by an --import or a "
        f"filter factory {REFERENCE_FORM} (default: none)",
    )
    tr.add_argument("--config", required=True, help=f"one of {', '.join(CONFIGURATIONS)}")
    tr.add_argument("--seed", required=True, type=int, help="training seed")
    tr.add_argument(
        "--preset", default="sb3", help="sb3, spinup or a preset YAML path (default: sb3)"
    )
    tr.add_argument(
        "--out",
        type=Path,
        default=Path("results/runs"),
        help="folder receiving the run folder (default: results/runs)",
    )
    tr.add_argument("--name", help="run folder name (default: derived from the run)")
    tr.add_argument("--total-steps", type=int, help="training budget (env steps)")
    tr.add_argument("--eval-every", type=int, help="env steps between evaluations")
    tr.add_argument("--eval-episodes", type=int, help="episodes per mode per evaluation")
    tr.add_argument("--final-episodes", type=int, help="episodes per mode after training")
    tr.add_argument(
        "--punish",
        help="comma-separated safety components to punish ('' for none; default: the "
        "configuration's)",
    )
    tr.add_argument(
        "--rta-profile",
        help=f"filter design profile: one of {', '.join(PROFILES)} (default: paper)",
    )
    tr.add_argument(
        "--task-variant",
        choices=list(TASK_VARIANTS),
        help="named env parameters: act3 (its environments' authors' reward code, scaled "
        "observations; the reading under which the paper's docking results reproduce) or "
        f"literal (the paper's text); default: {RunConfig.task_variant}",
    )
    tr.add_argument(
        "--init-from",
        type=Path,
        metavar="RUN_DIR",
        help="start from the trained model of this finished run folder (see docs/training.md)",
    )
    tr.add_argument("--threads", type=int, help="torch threads (default: 1)")
    tr.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set ppo.n_steps=512 (repeatable; YAML values)",
    )
    add_import_option(tr)
    tr.set_defaults(handler=run_train)

    ev = subparsers.add_parser(
        "evaluate",
        help=command_help("evaluate"),
        description="Re-run the final evaluation of RUN_DIR's model with and without its "
        "RTA, print a summary and compare with the stored final_eval.csv. The modules the "
        "run's config lists under imports are imported first.",
    )
    ev.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    ev.add_argument("--episodes", type=int, help="episodes per mode (default: the run's)")
    ev.add_argument(
        "--out",
        type=Path,
        help=f"write the rows to this new CSV file (default with --noise: RUN_DIR/"
        f"{NOISE_EVAL_FILE})",
    )
    ev.add_argument(
        "--noise",
        action="append",
        default=[],
        metavar="FILE_OR_YAML",
        help="evaluate under these noise settings instead: a YAML file or inline YAML of one "
        'setting or a list, e.g. "{obs_std: 0.05}" or "[{params: {mass: 1.2}}]" '
        "(repeatable; keys label, obs_std, action_std, params, seed; see docs/training.md). "
        "The rows go to a new file, with the settings beside it in a .yaml of the same name",
    )
    ev.add_argument(
        "--raw-actions",
        action="store_true",
        help="pass the policy's unclipped action to the filter (ACT3's semantics: an ASIF "
        "counts clipping as an intervention); default: SB3's clipped action",
    )
    ev.add_argument(
        "--actions",
        choices=ACTION_MODES,
        help="how the policy acts: its deterministic action, or actions sampled from its "
        "Gaussian with noise seeded by each episode's reset seed (default: the run's "
        "evaluation.actions; the rows record it in their actions column)",
    )
    add_import_option(ev)
    ev.add_argument(
        "--sequential",
        action="store_true",
        help="play the episodes one after another, not side by side (the same rows, "
        "slower; default: the run's evaluation.batched)",
    )
    ev.set_defaults(handler=run_evaluate)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    shortcuts = {
        "total_steps": "total_timesteps",
        "eval_every": "evaluation.every",
        "eval_episodes": "evaluation.episodes",
        "final_episodes": "evaluation.final_episodes",
        "rta_profile": "rta_profile",
        "task_variant": "task_variant",
        "threads": "torch_threads",
    }
    for attr, key in shortcuts.items():
        value = getattr(args, attr)
        if value is not None:
            overrides[key] = value
    if args.punish is not None:
        overrides["punished"] = [name for name in args.punish.split(",") if name]
    for item in args.set:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise TrainingConfigError(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key] = yaml.safe_load(text)
    return overrides


def _setup_logging() -> None:
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")


def run_train(args: argparse.Namespace) -> int:
    """Handle `rta-ablate train`; returns the exit code (2 for bad input)."""
    _setup_logging()
    spec = RunSpec(
        env=args.env,
        algo=args.algo,
        rta=args.rta,
        config=args.config,
        seed=args.seed,
        preset=args.preset,
        out_dir=args.out,
        name=args.name,
        overrides=_overrides(args),
        imports=args.imports,
        init_from=args.init_from,
    )
    result = train(spec)
    print(result.run_dir)
    return 0


def _noise_settings(values: list[str]) -> tuple[NoiseConfig, ...]:
    """The settings of the --noise arguments (files or inline YAML), in order."""
    settings: list[NoiseConfig] = []
    for i, value in enumerate(values):
        path = Path(value)
        try:
            text = path.read_text(encoding="utf-8") if path.is_file() else value
            data = yaml.safe_load(text)
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise TrainingConfigError(f"--noise {value!r}: not readable as YAML: {exc}") from None
        settings += parse_noise(data, f"--noise[{i}]")
    check_noise_names(settings, "--noise")
    return tuple(settings)


def run_evaluate(args: argparse.Namespace) -> int:
    """Handle `rta-ablate evaluate`; returns the exit code (2 for bad input)."""
    _setup_logging()
    noise = _noise_settings(args.noise)
    out = args.out
    if out is None and noise:
        out = args.run_dir / NOISE_EVAL_FILE
    if out is not None and out.exists():
        raise RunExistsError(
            f"{out} exists already; choose a new file with --out (e.g. "
            f"{args.run_dir / 'noise_eval_<name>.csv'})"
        )
    sidecar = out.with_name(f"{out.name.removesuffix('.csv')}.yaml") if out else None
    if noise and sidecar is not None and sidecar.exists():
        raise RunExistsError(f"{sidecar} exists already; choose another --out")
    import_modules(args.imports)
    rows = evaluate_run(
        args.run_dir,
        episodes=args.episodes,
        raw_actions=args.raw_actions,
        batched=False if args.sequential else None,
        noise=noise,
        actions=args.actions,
    )
    config = load_run_config(args.run_dir)
    components = tuple(rows[0].components) if rows else ()
    text = rows_to_csv(rows, components)
    for key, value in summarize(rows).items():
        print(f"{key}: {value:.6g}")
    stored = args.run_dir / FINAL_EVAL_FILE
    if (
        not noise
        and not args.raw_actions
        and args.actions in (None, config.evaluation.actions)
        and (args.episodes is None or args.episodes == config.evaluation.final_episodes)
    ):
        same = stored.is_file() and stored.read_text(encoding="utf-8") == text
        print(f"identical to {FINAL_EVAL_FILE}: {'yes' if same else 'no'}")
    if out is not None:
        out.write_text(text, encoding="utf-8")
        if noise and sidecar is not None:
            record = {
                "episodes": args.episodes or config.evaluation.final_episodes,
                "raw_actions": args.raw_actions,
                "actions": args.actions or config.evaluation.actions,
                "noise": [to_dict(s) for s in noise],
            }
            sidecar.write_text(yaml.safe_dump(record, sort_keys=False), encoding="utf-8")
            print(f"rows under noise written to {out}")
    return 0
