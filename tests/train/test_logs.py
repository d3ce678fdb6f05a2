"""TensorBoard export: curves.csv rows become per-seed scalars that read back exactly."""

from __future__ import annotations

import struct

import pytest

from hybridhrl.train import logs as tb
from hybridhrl.train.logs import read_csv, write_csv

event_pb2 = pytest.importorskip("tensorboardX.proto.event_pb2")


def read_scalars(run_dir):
    """{tag: [(step, value)]} from the TFRecord event files in `run_dir`."""
    out: dict = {}
    for path in sorted(run_dir.glob("events.out.tfevents.*")):
        data = path.read_bytes()
        pos = 0
        while pos < len(data):
            (length,) = struct.unpack("<Q", data[pos:pos + 8])
            record = data[pos + 12:pos + 12 + length]  # skip the length's CRC
            pos += 12 + length + 4  # and the record's
            event = event_pb2.Event.FromString(record)
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((event.step, v.simple_value))
    return out


def test_tags():
    assert tb.tag_of("test_success") == "test/success"
    assert tb.tag_of("loss_b") == "loss/b"
    assert tb.tag_of("qabs_t") == "q/mean_abs_t" and tb.tag_of("qmax_b") == "q/max_abs_b"
    assert tb.tag_of("td_p") == "td/p"
    assert tb.tag_of("epsilon") == "explore/epsilon"
    assert tb.tag_of("collision") == "train/collision"


def test_export_run_writes_each_seed_and_skips_blank_cells(tmp_path):
    rows = [
        {"chunk": 0, "seed": 0, "steps": 10, "env_steps": 40, "wall_s": 1.0, "success": 0.25,
         "epsilon": 0.5, "loss_b": 2.0, "test_success": ""},
        {"chunk": 0, "seed": 1, "steps": 10, "env_steps": 40, "wall_s": 1.0, "success": 0.75,
         "epsilon": 0.4, "loss_b": 1.0, "test_success": ""},
        {"chunk": 1, "seed": 0, "steps": 20, "env_steps": 80, "wall_s": 2.0, "success": 0.5,
         "epsilon": 0.3, "loss_b": 1.5, "test_success": 0.625},
    ]
    write_csv(tmp_path / "curves.csv", rows)
    log_dir = tb.export_run(tmp_path)
    assert log_dir == tmp_path / "tensorboard"
    seed0 = read_scalars(log_dir / "seed0")
    assert seed0["train/success"] == [(40, 0.25), (80, 0.5)]
    assert seed0["test/success"] == [(80, 0.625)]  # the blank cell of chunk 0 is left out
    assert seed0["loss/b"] == [(40, 2.0), (80, 1.5)]
    assert seed0["explore/epsilon"] == [(40, 0.5), (80, pytest.approx(0.3))]
    assert not {"train/chunk", "train/wall_s", "train/env_steps"} & set(seed0)
    assert read_scalars(log_dir / "seed1")["train/success"] == [(40, 0.75)]


def test_export_refuses_a_folder_without_curves(tmp_path):
    with pytest.raises(ValueError, match="no curves.csv"):
        tb.export_run(tmp_path)


def test_csv_round_trip(tmp_path):
    rows = [{"a": 1, "b": 0.5}, {"a": 2, "c": "x"}]
    write_csv(tmp_path / "r.csv", rows)
    assert read_csv(tmp_path / "r.csv") == [{"a": "1", "b": "0.5", "c": ""},
                                            {"a": "2", "b": "", "c": "x"}]
    assert read_csv(tmp_path / "missing.csv") == []
