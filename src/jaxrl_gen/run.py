"""``python -m jaxrl_gen.run``: train an algorithm on an environment.

With no arguments it trains PPO on the tiny built-in GridNav task on the CPU in under a minute
and prints where the results are. Options are read, in increasing priority, from the defaults,
the algorithm's defaults, ``--config FILE`` (TOML or YAML) and the command line.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from typing import Any, Sequence

from jaxrl_gen.config import FIELDS, Config, ConfigError, flags, load_file

EXIT_BAD_INPUT = 2


def _epilog() -> str:
    from jaxrl_gen.algos.registry import ALGOS
    from jaxrl_gen.envs.registry import presets

    algos = "\n".join(f"  {a.name:<12} {a.description}" for a in ALGOS.values())
    seen, envs = set(), []
    for p in presets().values():
        if p.name not in seen:
            seen.add(p.name)
            alias = f" (alias: {', '.join(p.aliases)})" if p.aliases else ""
            envs.append(f"  {p.name}{alias}: {p.description}")
    return (f"algorithms:\n{algos}\n\nenvironments:\n" + "\n".join(sorted(envs)) +
            "\n\nexamples:\n  python -m jaxrl_gen.run\n  python -m jaxrl_gen.run --num-seeds 4 --lr 1e-3\n"
            "  python -m jaxrl_gen.run --algo impala --env GridNav-8x8 --total-steps 200000\n"
            "  python -m jaxrl_gen.run --config experiments/gridnav_ppo.toml --out runs/mine\n"
            "  python -m jaxrl_gen.run --resume runs/mine\n"
            "  python -m jaxrl_gen.run --branch runs/mine --out runs/mine-int0 --int-coef 0\n")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxrl_gen.run", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Train an RL agent end to end in one compiled JAX program.", epilog=_epilog(),
    )
    p.add_argument("--config", metavar="FILE", help="TOML or YAML file of options (command line wins)")
    p.add_argument("--resume", metavar="DIR", help="continue the stopped run in DIR from its checkpoint")
    p.add_argument("--branch", metavar="DIR", help="train a new run (in --out) on from the checkpoint of the run in "
                   "DIR, with the traced options given here changed, e.g. --int-coef 0 or --coefs int_lr=1e-5")
    p.add_argument("--no-progress", action="store_true", help="do not print the progress line")
    p.add_argument("--sweep", nargs="+", metavar="KEY=SPEC", default=[],
                   help="sweep, e.g. lr=1e-4,3e-4 ent_coef=0,0.01 or lr=loguniform(1e-5,1e-2); traced keys "
                        "share one program, static keys split into one program per combination (see jaxrl_gen.sweep)")
    p.add_argument("--sweep-samples", type=int, metavar="N", help="random-search draws for distribution specs")
    p.add_argument("--max-memory", metavar="SIZE", help="device memory a sweep program may use, e.g. 8G "
                   "(default: what the device has); larger sweeps are split into several programs")
    defaults = Config()
    for name, f in FIELDS.items():
        d = getattr(defaults, name)
        kind = "traced" if f.metadata["traced"] else "static"
        choices = f.metadata.get("choices")
        extra = f"; one of {', '.join(choices)}" if choices else ""
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, metavar="X", default=argparse.SUPPRESS,
                       help=f"{f.metadata['help']}{extra} [{kind}; default: {d!r}]")
    return p


def resolve(argv: Sequence[str] | None = None) -> tuple[Config, argparse.Namespace]:
    """Parse arguments into a validated config (raises ConfigError on bad input).

    The sweep (if any) is parsed too and left in ``args.sweep_dims`` / ``args.sweep_samples``."""
    from jaxrl_gen.algos.registry import config_for, validate

    args = parser().parse_args(argv)
    cli = {k: v for k, v in vars(args).items() if k in FIELDS}
    file_opts: dict[str, Any] = load_file(args.config) if args.config else {}
    sweep_table = file_opts.pop("sweep", None)
    algo = cli.get("algo") or file_opts.get("algo") or Config().algo
    cfg = config_for(algo, file_opts)
    from jaxrl_gen.config import build

    cfg = build(cli, cfg)
    if not (args.resume or args.branch):  # a resumed or branched run's stored config is checked when main loads it
        validate(cfg)
    from jaxrl_gen import sweep

    dims, samples = sweep.parse_table(sweep_table) if sweep_table else ([], None)
    if args.sweep:
        cli_dims = sweep.parse_cli(args.sweep)
        dims = [d for d in dims if d.key not in {c.key for c in cli_dims}] + cli_dims
    args.sweep_dims = dims
    args.sweep_samples = args.sweep_samples if args.sweep_samples is not None else samples
    if dims:
        # validate every program's config now, before anything compiles
        sweep.group(cfg, sweep.expand(dims, args.sweep_samples, cfg.seed))
    args.max_memory_bytes = sweep.parse_memory(args.max_memory) if args.max_memory else None
    from jaxrl_gen.sharding import choose_layout, resolve_devices

    n_dev = len(resolve_devices(cfg.devices))
    if not dims and not (args.resume or args.branch):
        choose_layout(cfg.parallel, n_dev, cfg.num_seeds, cfg.num_envs)
    return cfg, args


def resume_options(args: argparse.Namespace, sweep_resume: bool) -> set[str]:
    """The names of the config options given beside ``--resume``: a resumed run keeps its stored
    config, so only ``--devices`` (this machine's) and, for a single run, ``--total-steps`` (a longer
    budget) may be given; anything else would be silently ignored, so it is an error."""
    allowed = {"devices"} if sweep_resume else {"devices", "total_steps"}
    given = {k for k in vars(args) if k in FIELDS}
    bad = sorted(given - allowed) + (["config"] if args.config else [])
    if bad:
        raise ConfigError(f"--resume continues the stored config of {args.resume}; {flags(bad)} cannot be changed "
                          f"there (allowed beside --resume: {flags(sorted(allowed))}; to train on with a traced option changed, use "
                          f"--branch {args.resume} --out NEW_DIR)")
    return given


def branch_from(args: argparse.Namespace, cfg: Config) -> Config:
    """``--branch SRC --out DST [options]``: the new run directory written (see :func:`jaxrl_gen.launch.branch`)
    and its config; the options given are applied to the source's stored config, as given on the command line.
    As on ``--resume``, the branch trains on this machine's devices (``cfg.devices``: ``--devices`` or the default)."""
    from jaxrl_gen.launch import branch

    if args.resume or args.config or args.sweep:
        raise ConfigError("--branch starts from the stored config of its source run; it takes no --resume, "
                          "--config or --sweep")
    given = {k: v for k, v in vars(args).items() if k in FIELDS}
    out = given.pop("out", None)
    if not out:
        raise ConfigError(f"--branch {args.branch} needs --out NEW_DIR: the branch trains into a directory of its own")
    given.setdefault("devices", cfg.devices)
    return branch(args.branch, out, given)


def main(argv: Sequence[str] | None = None) -> int:
    from pathlib import Path

    try:
        cfg, args = resolve(argv)
        sweep_resume = False
        if args.branch:
            cfg = branch_from(args, cfg)
            args.resume = cfg.out  # the branch trains on as a resumed run of its own directory
        elif args.resume:
            sweep_resume = (Path(args.resume) / "sweep.json").exists()
            given = resume_options(args, sweep_resume)
            if not sweep_resume:
                from jaxrl_gen.algos.registry import validate
                from jaxrl_gen.launch import extended
                from jaxrl_gen.rundir import RunDir

                # the stored config, on the devices of this machine (a run may move between machines),
                # with the budget given on the command line (already parsed into cfg by resolve)
                stored, _ = RunDir(args.resume).read_config()
                total = cfg.total_steps if "total_steps" in given else stored.total_steps
                cfg = extended(stored.replace(devices=cfg.devices), total)
                validate(cfg)
    except (ConfigError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from jaxrl_gen.rundir import RunDirBusy

    try:
        return _train(cfg, args, sweep_resume)
    except RunDirBusy as e:  # another process trains into that directory; raised before compiling
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _train(cfg: Config, args: argparse.Namespace, sweep_resume: bool) -> int:
    """Train the resolved run or sweep, print where its results are; the exit code."""
    import jax

    from jaxrl_gen.launch import default_run_dir, train_run

    if args.sweep_dims or sweep_resume:
        from jaxrl_gen.sweep import run_sweep

        out = args.resume or cfg.out or str(default_run_dir(cfg)) + "-sweep"
        res = run_sweep(cfg, args.sweep_dims, args.sweep_samples, out, args.max_memory_bytes,
                        resume=sweep_resume, progress=not args.no_progress)
        state = "interrupted (continue with --resume)" if res["interrupted"] else "done"
        print(f"sweep {state}: {len(res['settings'])} setting(s); results: {out}/ "
              f"(summarise with: python -m jaxrl_gen.report {out})")
        return 130 if res["interrupted"] else 0

    steps = cfg.updates_run * cfg.batch_size
    rounded = (f" (total_steps {cfg.total_steps:,} as whole chunks of log_every={cfg.log_every} updates of "
               f"{cfg.batch_size:,} steps)" if steps != cfg.total_steps else "")
    print(f"[jaxrl_gen] {cfg.algo} on {cfg.env}: {cfg.num_seeds} seed(s) x {cfg.num_envs} envs x "
          f"{cfg.num_steps} steps, {cfg.updates_run} updates, {steps:,} env steps per seed{rounded}, "
          f"device {jax.devices()[0].device_kind}", file=sys.stderr)
    summary = train_run(cfg, args.resume or cfg.out or None, resume=bool(args.resume), progress=not args.no_progress)
    f = summary.final
    state = "interrupted (checkpoint written; continue with --resume)" if summary.interrupted else "done"
    print(textwrap.dedent(f"""\
        {state}: {summary.updates} updates, {summary.env_steps:,} env steps per seed in {summary.seconds:.1f} s
        final return: train episodes {f['train/episode_return']:.3f} | eval on train levels {f['eval_train/return']:.3f} | eval on held-out levels {f['eval_test/return']:.3f}
        results: {summary.run_dir}/ (config.json, metrics.jsonl, learning_curve.png, checkpoint/)"""))
    return 130 if summary.interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
