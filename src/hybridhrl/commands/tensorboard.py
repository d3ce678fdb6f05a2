"""`hybridhrl tensorboard`: export a training run's curves.csv as TensorBoard events.

    hybridhrl tensorboard runs/lt          # -> runs/lt/tensorboard/seed*/
    tensorboard --logdir runs/lt/tensorboard

One event folder per seed (`LOG_DIR/seed{s}`); tags as `hybridhrl.train.logs.tag_of`. A log
folder that already holds events (e.g. from `train --tensorboard`) is refused, since
TensorBoard would show every curve twice; `--overwrite` first deletes the event files in its
seed*/ folders (nothing else). Needs tensorboardX (`pip install 'hybridhrl[tensorboard]'`).
"""

from __future__ import annotations

from pathlib import Path

from hybridhrl.commands import UserError, check_input_dir, check_output_dir, progress

EVENTS_GLOB = "seed*/events.out.tfevents.*"


def add_arguments(parser):
    parser.add_argument("run", metavar="RUN_DIR", help="a `hybridhrl train --out` folder")
    parser.add_argument("--log-dir", default=None, metavar="DIR",
                        help="where the events go (default: RUN_DIR/tensorboard)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the events already in the log folder")


def run(args) -> int:
    run_dir = check_input_dir(args.run, "run folder")
    log_dir = check_output_dir(run_dir / "tensorboard" if args.log_dir is None
                               else Path(args.log_dir), what="log folder")
    from hybridhrl.train.logs import INSTALL_HINT, curve_rows, export_run

    rows = curve_rows(run_dir)  # ValueError naming the file for a missing or damaged one
    old = sorted(log_dir.glob(EVENTS_GLOB)) if log_dir.is_dir() else []
    if old and not args.overwrite:
        raise UserError(f"log folder {str(log_dir)!r} already holds TensorBoard events; pass "
                        "--overwrite to replace them, or --log-dir elsewhere")
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        raise UserError(f"exporting needs tensorboardX: {INSTALL_HINT}") from None
    for path in old:  # every check passed: only now is anything changed
        path.unlink()
    with progress(len(rows), "tensorboard", unit="row") as bar:
        export_run(run_dir, log_dir, progress=bar.update)
    print(f"wrote {len(rows)} rows to {log_dir} (tensorboard --logdir {log_dir})")
    return 0
