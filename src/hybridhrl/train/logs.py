"""Training curves: curves.csv, and the same rows as TensorBoard scalars (optional:
`pip install 'hybridhrl[tensorboard]'`).

TensorBoard: one run folder per seed (`LOG_DIR/seed{s}`), so TensorBoard overlays the seeds;
the x axis is the environment steps per seed. Tags: `train/<outcome or reward>`,
`test/<metric>` (held-out evaluations: every `evaluate.metrics` key, e.g. `test/success`,
`test/forced_brake`, `test/safe_success`, `test/comfortable`), `loss/<layer>`, the
layer's Q statistics `q/mean_abs_<layer>`, `q/max_abs_<layer>` and `td/<layer>` (mean |TD
error|), `explore/epsilon`. The rows are `curves.csv`'s (hybridhrl.train.driver.chunk_rows),
so an old run can be exported after the fact:

    hybridhrl tensorboard runs/lt          # -> runs/lt/tensorboard/seed*/
    tensorboard --logdir runs/lt/tensorboard
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from hybridhrl._io import atomic_write_text

INSTALL_HINT = "pip install 'hybridhrl[tensorboard]' (tensorboardX)"
_NOT_SCALARS = {"chunk", "seed", "steps", "env_steps", "wall_s"}
_EXPORT_BATCH = 256  # rows per flush when exporting a run


def write_csv(path: Path, rows: list[dict]) -> None:
    """Write `rows` (dicts; the union of their keys, in first-seen order, is the header)
    atomically as CSV."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def read_csv(path: Path) -> list[dict]:
    """The rows of a CSV file as dicts of strings ([] when there is no file)."""
    if not Path(path).is_file():
        return []
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


class TensorBoardUnavailable(RuntimeError):
    """tensorboardX is not installed."""


def tag_of(column: str) -> str:
    """TensorBoard tag of a curves.csv column, e.g. 'test_success' -> 'test/success'."""
    if column.startswith("test_"):
        return "test/" + column[len("test_"):]
    if column.startswith("loss"):
        return "loss/" + (column[len("loss_"):] or "total")
    for prefix, tag in (("qabs_", "q/mean_abs_"), ("qmax_", "q/max_abs_"), ("td_", "td/")):
        if column.startswith(prefix):
            return tag + column[len(prefix):]
    if column == "epsilon":
        return "explore/epsilon"
    return "train/" + column


class TensorBoardLog:
    """Writes curves.csv rows as scalars, one event folder per seed."""

    def __init__(self, log_dir, num_seeds: int):
        try:
            from tensorboardX import SummaryWriter
        except ImportError as err:
            raise TensorBoardUnavailable(
                f"TensorBoard logging needs tensorboardX: {INSTALL_HINT}") from err
        self.log_dir = Path(log_dir)
        self._writers = [SummaryWriter(str(self.log_dir / f"seed{s}")) for s in range(num_seeds)]

    def write(self, rows: list[dict]) -> None:
        """Add every numeric column of `rows` (dicts with 'seed' and 'env_steps')."""
        for row in rows:
            writer = self._writers[int(row["seed"])]
            step = int(float(row["env_steps"]))
            for column, value in row.items():
                if column in _NOT_SCALARS or value in (None, ""):
                    continue
                writer.add_scalar(tag_of(column), float(value), step)
        for writer in self._writers:
            writer.flush()

    def close(self) -> None:
        for writer in self._writers:
            writer.close()


def curve_rows(run_dir) -> list[dict]:
    """The rows of `run_dir/curves.csv`, checked: every row has an integer `seed` and
    `env_steps`, every other cell is empty or a number. ValueError naming the file otherwise."""
    curves = Path(run_dir) / "curves.csv"
    if not Path(run_dir).is_dir():
        raise ValueError(f"run folder {str(run_dir)!r} does not exist")
    if not curves.is_file():
        raise ValueError(f"no curves.csv in {str(run_dir)!r} (is it a `hybridhrl train --out` "
                         "folder?)")
    try:
        rows = read_csv(curves)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ValueError(f"{str(curves)!r} is not a readable CSV file ({err})") from None
    if not rows:
        raise ValueError(f"{str(curves)!r} holds no rows")
    for i, row in enumerate(rows, start=2):  # line numbers, after the header
        for column, value in row.items():
            if column is None or value is None:
                raise ValueError(f"{str(curves)!r} line {i}: not as many cells as columns")
            if column in ("seed", "env_steps"):
                if not value.strip().isdigit():
                    raise ValueError(f"{str(curves)!r} line {i}: {column} = {value!r} must be "
                                     "a whole number >= 0")
            elif column not in _NOT_SCALARS and value != "":
                try:
                    float(value)
                except ValueError:
                    raise ValueError(f"{str(curves)!r} line {i}: {column} = {value!r} is not "
                                     "a number") from None
        if "seed" not in row or "env_steps" not in row:
            raise ValueError(f"{str(curves)!r} has no 'seed' and 'env_steps' columns (not "
                             "written by `hybridhrl train`)")
    return rows


def export_run(run_dir, log_dir=None, progress=None) -> Path:
    """Write `run_dir/curves.csv` as TensorBoard events (default `run_dir/tensorboard`);
    `progress(n)` is called after every n rows written. The rows are checked (`curve_rows`)
    before anything is written."""
    rows = curve_rows(run_dir)
    log_dir = Path(log_dir) if log_dir is not None else Path(run_dir) / "tensorboard"
    num_seeds = 1 + max(int(r["seed"]) for r in rows)
    log = TensorBoardLog(log_dir, num_seeds)
    try:
        for start in range(0, len(rows), _EXPORT_BATCH):
            batch = rows[start:start + _EXPORT_BATCH]
            log.write(batch)
            if progress is not None:
                progress(len(batch))
    finally:
        log.close()
    return log_dir
