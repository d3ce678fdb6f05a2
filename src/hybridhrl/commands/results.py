"""`hybridhrl results`: a markdown results table over training runs and evaluation JSONs.

    hybridhrl results runs/lt_hybrid2 runs/gs_hybrid3 [--eval rule.json] [--out results.md]

Each RUN_DIR is a finished `hybridhrl train --out` folder (its summary.json: mean ± std over
the seeds); `--eval` adds a `hybridhrl evaluate --out` JSON (one policy, no spread). See
`hybridhrl.evaluate.results` for the columns.
"""

from __future__ import annotations

from hybridhrl.commands import UserError, check_output_file


def add_arguments(parser):
    parser.add_argument("runs", nargs="*", metavar="RUN_DIR",
                        help="training output folders (with summary.json)")
    parser.add_argument("--eval", "--rule", dest="evals", action="append", default=[],
                        metavar="JSON", help="an evaluation JSON of `hybridhrl evaluate --out` "
                        "(repeatable; --rule is the old name)")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="also write the table to this markdown file (.md)")


def run(args) -> int:
    if not args.runs and not args.evals:
        raise UserError("give at least one RUN_DIR or --eval JSON (see 'hybridhrl results "
                        "--help')")
    out = None if args.out is None else check_output_file(args.out, (".md",))

    from hybridhrl._io import atomic_write_text
    from hybridhrl.evaluate.results import eval_rows, markdown, run_rows

    rows = ([r for p in args.evals for r in eval_rows(p)]
            + [r for f in args.runs for r in run_rows(f)])
    text = markdown(rows)
    print(text)
    if out is not None:
        atomic_write_text(out, text + "\n")
    return 0
