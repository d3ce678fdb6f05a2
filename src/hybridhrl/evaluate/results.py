"""Results table over training runs: mean ± spread over seeds, in the paper's column order.

    hybridhrl results runs/lt_hybrid2 runs/gs_hybrid3 [--eval rule.json]

Each run folder is the `--out` of `hybridhrl train` (its `summary.json` holds the final
500-case evaluation of every seed; `run_rows`); `eval_rows` reads evaluation JSONs of
`hybridhrl evaluate --out` (one policy, no spread). Rows are grouped by scenario; every cell
is `mean ± std` over the seeds (population std, as in `summary.json`), rates in percent;
`wall/seed` is the training wall-clock divided by the number of seeds trained side by side.
A run trained with `ensemble_size` K > 1 adds a row for its seed ensembles: the spread is
over the ensembles (`seeds` counts them) and the wall-clock is K seeds' (what one ensemble
policy costs).
"""

from __future__ import annotations

import json
from pathlib import Path

from hybridhrl.evaluate.tables import COLUMNS


class ResultsError(ValueError):
    """A run folder or evaluation JSON that cannot be tabulated (the message names it)."""


def _load(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ResultsError(f"{path}: not a readable JSON file ({err})") from None
    if not isinstance(doc, dict):
        raise ResultsError(f"{path}: holds a JSON {type(doc).__name__}, not an object")
    return doc


def _malformed(path, what: str, err: Exception) -> ResultsError:
    why = f"no {err.args[0]!r}" if isinstance(err, KeyError) else str(err)
    return ResultsError(f"{path}: not {what} ({why})")


def run_rows(folder: str | Path) -> list[dict]:
    """The rows of one training run: its seeds' (`run_row`), then its seed ensembles' when
    it has them (ensemble_size K > 1). ValueError (ResultsError) naming the file when the
    folder holds no finished, evaluated run."""
    summary = _run_summary(folder)
    try:
        row = _seed_row(summary)
        ens = summary.get("final_eval_ensemble")
        if not ens:
            return [row]
        k = int(summary["config"].get("ensemble_size", 1))
        return [row, {**row, "label": f"{row['label']}, ensembles of {k} seeds",
                      "seeds": row["seeds"] // k, "wall_per_seed": row["wall_per_seed"] * k,
                      "metrics": _mean_std(ens)}]
    except (KeyError, TypeError, AttributeError, ValueError, ZeroDivisionError) as err:
        if isinstance(err, ResultsError):
            raise
        raise _malformed(Path(folder) / "summary.json", "a `hybridhrl train` summary",
                         err) from None


def run_row(folder: str | Path) -> dict:
    """One training run: {scenario, label, seeds, wall_per_seed, metrics: {key: (mean, std)}}."""
    return run_rows(folder)[0]


def _run_summary(folder: str | Path) -> dict:
    """A run's summary.json, refused without a final evaluation."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultsError(f"{folder}: no such folder (give `hybridhrl train --out` folders)")
    if not (folder / "summary.json").is_file():
        raise ResultsError(f"{folder}/summary.json does not exist (not a `hybridhrl train "
                           "--out` folder, or the run has not finished)")
    summary = _load(folder / "summary.json")
    if not summary.get("final_eval"):
        raise ResultsError(f"{folder}/summary.json has no final_eval (run trained with "
                           "--no-eval or not finished)")
    return summary


def _mean_std(aggregate: dict) -> dict:
    """{metric: (mean, std)} from an aggregate over seeds or ensembles (summary.json)."""
    return {k: (float(v["mean"]), float(v["std"])) for k, v in aggregate.items()}


def _seed_row(summary: dict) -> dict:
    cfg = summary["config"]
    seeds = int(cfg["num_seeds"])
    steps = int(summary.get("steps_per_env", cfg["total_steps"]))
    return {
        "scenario": str(cfg["scenario"]),
        "label": f"{cfg['agent']} ({steps // 1000}k steps/env)",
        "seeds": seeds,
        "wall_per_seed": float(summary["wall_s"]) / seeds,
        "metrics": _mean_std(summary["final_eval"]),
    }


def eval_rows(path: str | Path) -> list[dict]:
    """The rows of an evaluation JSON (`hybridhrl evaluate --out`: one result, or
    {"results": [...]} for several scenarios), without spread; metrics without a value
    (e.g. time_to_cross when nothing succeeded) are left empty."""
    path = Path(path)
    doc = _load(path)
    try:
        docs = doc.get("results", [doc])
        return [{"scenario": str(d["scenario"]), "label": str(d["policy"]), "seeds": 1,
                 "wall_per_seed": None,
                 "metrics": {k: (float(v), 0.0) for k, v in d["metrics"].items()
                             if v is not None}} for d in docs]
    except (KeyError, TypeError, AttributeError, ValueError) as err:
        raise _malformed(path, "a `hybridhrl evaluate --out` result", err) from None


def _cell(mean_std, kind: str, spread: bool) -> str:
    if mean_std is None:
        return "-"
    m, s = mean_std
    if kind == "rate":
        m, s, fmt = 100.0 * m, 100.0 * s, "{:.1f}"
    elif kind == "step":
        fmt = "{:.0f}"
    else:
        fmt = "{:.1f}"
    return fmt.format(m) + (" ± " + fmt.format(s) if spread else "")


def markdown(rows: list[dict]) -> str:
    """Markdown tables, one per scenario, columns as the paper's tables plus seeds and wall."""
    out = []
    for scenario in sorted({r["scenario"] for r in rows}):
        head = (["policy", "seeds"] + [name + (" [%]" if kind == "rate" else "")
                                       for _, name, kind in COLUMNS] + ["wall/seed [s]"])
        out += [f"**{scenario}**", "", "| " + " | ".join(head) + " |",
                "|---|" + "---:|" * (len(head) - 1)]
        for r in (r for r in rows if r["scenario"] == scenario):
            spread = r["seeds"] > 1
            cells = [_cell(r["metrics"].get(k), kind, spread) for k, _, kind in COLUMNS]
            wall = "-" if r["wall_per_seed"] is None else f"{r['wall_per_seed']:.0f}"
            out.append("| " + " | ".join([r["label"], str(r["seeds"])] + cells + [wall]) + " |")
        out.append("")
    return "\n".join(out)
