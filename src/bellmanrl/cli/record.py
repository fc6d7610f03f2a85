"""``bellmanrl record RUN_DIR --out episode.gif``: render one episode of a trained policy."""

from __future__ import annotations

from bellmanrl.cli.common import add_env_options, parse_env_kwargs
from bellmanrl.errors import ConfigError


def register(subparsers) -> None:
    p = subparsers.add_parser("record", help="render an episode of a trained run to GIF/MP4",
                              description="Render one episode of RUN_DIR's policy to a GIF (or MP4 with imageio-ffmpeg).")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", default="episode.gif", metavar="FILE", help="output .gif or .mp4 (default episode.gif)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of greedy ones")
    p.add_argument("--seed", type=int, help="episode seed (default config.seed + 10000)")
    p.add_argument("--max-steps", type=int, default=1000, metavar="N", help="stop after N steps (default 1000)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    add_env_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bellmanrl.deep.evaluation import record
    from bellmanrl.deep.seeds import is_parent, seed_dirs

    if is_parent(args.run_dir):
        raise ConfigError(f"{args.run_dir} is a folder of seeds; record one of them, e.g. {seed_dirs(args.run_dir)[0]}")

    out = record(args.run_dir, args.out, deterministic=not args.stochastic, seed=args.seed,
                 max_steps=args.max_steps, fps=args.fps, env_kwargs=parse_env_kwargs(args.env_kwarg),
                 gym_packages=args.gym_packages)
    merged = out["frames"] - out["frames_written"]
    note = f" ({out['frames']} rendered; {merged} identical consecutive frames merged by the writer)" if merged else ""
    print(f"wrote {out['out']}: {out['frames_written']} frames{note}, episode return {out['return']:.1f} "
          f"in {out['length']} steps")
    return 0
