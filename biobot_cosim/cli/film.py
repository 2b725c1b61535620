"""``animate``: a film of a finished run, from its result folder."""

from __future__ import annotations

import sys

INTERRUPTED = 130  # the shell's status of a command ended by SIGINT


def cmd_animate(args) -> int:
    from tqdm import tqdm

    from ..results import film

    bar = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, unit="frame", desc="rendering", file=sys.stderr, disable=args.quiet or None)
        bar.update(done - bar.n)

    try:  # SIGTERM arrives as KeyboardInterrupt, as Ctrl-C does (cli.main)
        made = film.render(
            args.result,
            args.output,
            speed=args.speed,
            fps=args.fps,
            colour_by=args.colour_by,
            progress=progress,
            overwrite=args.overwrite,
        )
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
            bar = None
        print("interrupted: no film written (the partial file was removed)", file=sys.stderr)
        return INTERRUPTED
    finally:
        if bar is not None:
            bar.close()
    seconds = made.n_frames / (args.fps or film.FPS)
    per_beat = f", {made.frames_per_beat:.3g} frames per beat" if made.frames_per_beat else ""  # 1.5, not "2"
    print(
        f"{made.path}: {made.n_frames} frames, {made.size_px[0]} x {made.size_px[1]} px, "
        f"{seconds:.1f} s of film{per_beat}"
    )
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("animate", help="render a film (MP4 or GIF) of a run from its result folder")
    p.add_argument("result", metavar="RESULT_DIR", help="a run's result folder (holding timeseries.csv)")
    p.add_argument("-o", "--output", metavar="FILE", help="FILE.mp4 or FILE.gif (default: RESULT_DIR/film.mp4)")
    p.add_argument(
        "--speed",
        type=float,
        help="simulated seconds per second of film (default 2.5: a 1.5 s beat on 12 frames, a 60 s run in 24 s)",
    )
    p.add_argument("--fps", type=float, help="frames per second of film (default 20)")
    p.add_argument(
        "--colour-by", choices=("force", "slip"), default="force", help="leg colours: normal force or stick/slip"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true", help="replace the -o file if it exists (else refused)")
    p.set_defaults(func=cmd_animate)
