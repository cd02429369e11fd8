"""Tests of the task-flow data set type and its NPZ / CSV formats (warehouse_env.flow.formats)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from warehouse_env.flow.formats import (
    TaskFlowDataset,
    load,
    load_csv,
    load_npz,
    save_csv,
    save_npz,
)


def _dataset(T: int = 50, N: int = 4, seed: int = 0, **kw: object) -> TaskFlowDataset:
    rng = np.random.default_rng(seed)
    counts = rng.poisson(0.4, size=(T, N)).astype(np.float32)
    return TaskFlowDataset(name="toy", counts=counts, **kw)  # type: ignore[arg-type]


def _assert_same(a: TaskFlowDataset, b: TaskFlowDataset) -> None:
    assert a.counts.dtype == b.counts.dtype == np.float32
    assert a.counts.tobytes() == b.counts.tobytes()
    assert a.interval_s == b.interval_s
    assert a.start_time == b.start_time
    if a.adjacency is None:
        assert b.adjacency is None
    else:
        assert b.adjacency is not None and a.adjacency.tobytes() == b.adjacency.tobytes()
    if a.extra_features is None:
        assert b.extra_features is None
    else:
        assert b.extra_features is not None
        assert a.extra_features.tobytes() == b.extra_features.tobytes()


# ----------------------------------------------------------------------------- the type


def test_datasets__converts_numeric_counts_to_float32_copy() -> None:
    raw = np.array([[0, 1], [2, 3]], dtype=np.int64)
    data = TaskFlowDataset("x", raw)
    assert data.counts.dtype == np.float32
    assert data.counts.tolist() == [[0.0, 1.0], [2.0, 3.0]]
    raw[0, 0] = 9
    assert data.counts[0, 0] == 0.0
    assert (data.num_frames, data.num_sectors) == (2, 2)
    assert data.start_time == np.datetime64("2026-01-05T00:00:00", "s")
    assert data.interval_s == 30.0


def test_datasets__nan_count_names_index() -> None:
    counts = np.zeros((2000, 6))
    counts[1234, 5] = np.nan
    with pytest.raises(ValueError, match=r"counts\[1234, 5\] is NaN"):
        TaskFlowDataset("x", counts)


def test_datasets__inf_and_negative_counts_name_index() -> None:
    counts = np.zeros((3, 3))
    counts[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"counts\[2, 1\] is inf"):
        TaskFlowDataset("x", counts)
    counts[2, 1] = -2
    with pytest.raises(ValueError, match=r"counts\[2, 1\] is negative \(-2.0\)"):
        TaskFlowDataset("x", counts)
    with pytest.raises(ValueError, match=r"counts\[0, 0\] = 1e\+39 overflows float32"):
        TaskFlowDataset("x", np.full((1, 1), 1e39))


def test_datasets__rejects_non_numeric_and_wrong_shapes() -> None:
    with pytest.raises(ValueError, match="counts has non-numeric dtype <U1"):
        TaskFlowDataset("x", np.array([["a", "b"]]))
    with pytest.raises(ValueError, match=r"counts has shape \(5,\); expected \(num_frames"):
        TaskFlowDataset("x", np.zeros(5))
    with pytest.raises(
        ValueError, match=r"adjacency has shape \(5, 6\); expected \(6, 6\) for 6 sectors"
    ):
        TaskFlowDataset("x", np.zeros((3, 6)), adjacency=np.zeros((5, 6)))
    with pytest.raises(ValueError, match=r"adjacency\[1, 2\] is NaN"):
        adj = np.zeros((3, 3))
        adj[1, 2] = np.nan
        TaskFlowDataset("x", np.zeros((4, 3)), adjacency=adj)
    with pytest.raises(ValueError, match=r"extra_features has shape \(4, 2, 1\); expected \(4, 3"):
        TaskFlowDataset("x", np.zeros((4, 3)), extra_features=np.zeros((4, 2, 1)))
    with pytest.raises(ValueError, match=r"extra_features\[0, 1, 0\] is NaN"):
        extra = np.zeros((4, 3, 1))
        extra[0, 1, 0] = np.nan
        TaskFlowDataset("x", np.zeros((4, 3)), extra_features=extra)
    with pytest.raises(ValueError, match="interval_s must be a positive finite number, got 0"):
        TaskFlowDataset("x", np.zeros((4, 3)), interval_s=0)
    with pytest.raises(ValueError, match="start_time 'yesterday' is not an ISO 8601"):
        TaskFlowDataset("x", np.zeros((4, 3)), start_time="yesterday")  # type: ignore[arg-type]


def test_datasets__time_features_hand_example() -> None:
    data = TaskFlowDataset(
        "x",
        np.zeros((3, 2)),
        interval_s=30.0,
        start_time=np.datetime64("2026-01-05T23:59:30"),  # a Monday
    )
    assert data.start_time == np.datetime64("2026-01-05T23:59:30", "s")
    times = data.frame_times()
    assert times.dtype == np.dtype("datetime64[s]")
    assert times[1] == np.datetime64("2026-01-06T00:00:00", "s")
    tod = data.time_of_day()
    assert tod.dtype == np.float32
    assert tod[0] == np.float32(86370 / 86400)
    assert tod[1] == 0.0
    assert tod[2] == np.float32(30 / 86400)
    dow = data.day_of_week()
    assert dow.dtype == np.int64
    assert dow.tolist() == [0, 1, 1]


def test_datasets__day_of_week_over_a_week_and_time_of_day_below_one() -> None:
    data = TaskFlowDataset("x", np.zeros((7 * 24, 1)), interval_s=3600.0)
    assert data.day_of_week().tolist() == [d for d in range(7) for _ in range(24)]
    assert data.time_of_day().max() < 1.0
    fine = TaskFlowDataset(
        "x", np.zeros((4, 1)), interval_s=0.001, start_time=np.datetime64("2026-01-05T23:59:59")
    )
    assert np.all(fine.time_of_day() < 1.0)


def test_datasets__tensor_shape_and_feature_order() -> None:
    counts = np.arange(12, dtype=np.float32).reshape(4, 3)
    extra = np.stack([counts * 10, counts * 100], axis=2)
    data = TaskFlowDataset(
        "x",
        counts,
        interval_s=21600.0,
        start_time=np.datetime64("2026-01-06T00:00:00"),
        extra_features=extra,
    )
    X = data.tensor()
    assert X.shape == (3, 4, 5) and X.dtype == np.float32
    assert np.array_equal(X[:, :, 0], counts.T)
    assert np.array_equal(X[:, :, 1], counts.T * 10)
    assert np.array_equal(X[:, :, 2], counts.T * 100)
    assert np.allclose(X[0, :, 3], [0.0, 0.25, 0.5, 0.75])
    assert np.allclose(X[:, :, 4], 1 / 7)  # Tuesday
    bare = data.tensor(time_features=False)
    assert bare.shape == (3, 4, 3)
    assert TaskFlowDataset("y", counts).tensor().shape == (3, 4, 3)


def test_datasets__slice_frames_moves_start_time() -> None:
    data = _dataset(T=100, extra_features=np.ones((100, 4, 2)))
    part = data.slice_frames(10, 30)
    assert part.num_frames == 20
    assert np.array_equal(part.counts, data.counts[10:30])
    assert part.start_time == data.start_time + np.timedelta64(300, "s")
    assert part.extra_features is not None and part.extra_features.shape == (20, 4, 2)
    assert np.array_equal(part.time_of_day(), data.time_of_day()[10:30])
    with pytest.raises(ValueError, match=r"slice \[90, 120\) is out of range for 100 frames"):
        data.slice_frames(90, 120)


# ----------------------------------------------------------------------------- NPZ


def test_datasets__npz_round_trip_bit_for_bit(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    data = TaskFlowDataset(
        name="site",
        counts=rng.gamma(0.3, 2.0, size=(40, 5)).astype(np.float32),
        interval_s=15.0,
        start_time=np.datetime64("2025-03-02T07:00:05"),
        adjacency=rng.uniform(size=(5, 5)),
        extra_features=rng.normal(size=(40, 5, 2)),
    )
    path = tmp_path / "site_data.npz"
    save_npz(data, path)
    back = load_npz(path)
    _assert_same(data, back)
    assert back.name == "site"
    assert load_npz(path, name="other").name == "other"


def test_datasets__npz_minimal_external_file_uses_defaults(tmp_path: Path) -> None:
    path = tmp_path / "ext.npz"
    np.savez(path, counts=np.ones((6, 2), dtype=np.int32), start_time=np.int64(1_767_571_200))
    data = load_npz(path, interval_s=3600)
    assert data.name == "ext"
    assert data.interval_s == 3600.0
    assert data.start_time == np.datetime64("2026-01-05T00:00:00", "s")
    np.savez(path, counts=np.ones((6, 2, 1)))
    assert load_npz(path, interval_s=30.0).extra_features is None


def test_load_npz__without_interval_s_key_or_argument_is_an_error_naming_file(
    tmp_path: Path,
) -> None:
    path = tmp_path / "weekly.npz"
    np.savez(path, counts=np.ones((6, 2)))
    with pytest.raises(
        ValueError,
        match=r"weekly.npz: no 'interval_s' key, so the frame length is unknown; pass it "
        r"\(--interval-s SECONDS, or interval_s=SECONDS\) or store it in the file",
    ):
        load_npz(path)
    assert load(str(path), interval_s=604800.0).interval_s == 604800.0


def test_load_npz__given_interval_s_disagreeing_with_the_file_names_both(tmp_path: Path) -> None:
    path = tmp_path / "hourly.npz"
    save_npz(_dataset(interval_s=3600.0), path)
    with pytest.raises(
        ValueError,
        match=r"hourly.npz: the file's 'interval_s' is 3600 s but 1800 s was given "
        r"\(--interval-s / interval_s\); they must agree",
    ):
        load_npz(path, interval_s=1800)
    assert load_npz(path, interval_s=3600).interval_s == 3600.0
    with pytest.raises(ValueError, match=r"interval_s must be a positive finite number, got -1"):
        load_npz(path, interval_s=-1)


def test_load_npz__text_file_named_npz_says_it_is_not_an_npz_archive(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    path.write_text("timestamp,sector,count\n0,0,1\n")
    with pytest.raises(
        ValueError,
        match=r"x.npz: not an .npz archive \(a NumPy zip\); the file begins with "
        r"'timestamp,sector,count'\. Write one with numpy.savez",
    ):
        load_npz(path)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(
        ValueError,
        match=r"empty.npz: not an .npz archive \(a NumPy zip\); the "
        r"file is empty",
    ):
        load_npz(empty)


def test_load_npz__rejects_negative_adjacency_naming_file_and_entry(tmp_path: Path) -> None:
    path = tmp_path / "graph.npz"
    adjacency = np.ones((3, 3))
    adjacency[1, 2] = -0.5
    np.savez(path, counts=np.ones((4, 3)), interval_s=np.float64(60.0), adjacency=adjacency)
    with pytest.raises(
        ValueError,
        match=r"graph.npz: adjacency\[1, 2\] is negative \(-0.5\); sector adjacency weights "
        r"must be >= 0",
    ):
        load_npz(path)


@pytest.mark.parametrize(
    ("adjacency", "pattern"),
    [
        (
            np.ones((3, 2)),
            r"graph.npz: adjacency has shape \(3, 2\); expected \(3, 3\) for 3 sectors",
        ),
        (
            np.ones((2, 2)),
            r"graph.npz: adjacency has shape \(2, 2\); expected \(3, 3\) for 3 sectors",
        ),
        (
            np.array([[1.0, np.nan, 0], [0, 1, 0], [0, 0, 1]]),
            r"graph.npz: adjacency\[0, 1\] is NaN",
        ),
        (
            np.array([[1.0, 0, 0], [0, 1, np.inf], [0, 0, 1]]),
            r"graph.npz: adjacency\[1, 2\] is inf",
        ),
    ],
)
def test_load_npz__rejects_non_square_mismatched_or_non_finite_adjacency_naming_file(
    tmp_path: Path, adjacency: np.ndarray, pattern: str
) -> None:
    path = tmp_path / "graph.npz"
    np.savez(path, counts=np.ones((4, 3)), interval_s=np.float64(60.0), adjacency=adjacency)
    with pytest.raises(ValueError, match=pattern):
        load_npz(path)


@pytest.mark.parametrize(
    ("arrays", "pattern"),
    [
        ({"adjacency": np.zeros((2, 2))}, r"bad.npz: key 'counts' is missing"),
        ({"counts": np.zeros(5)}, r"bad.npz: 'counts' has 1 dimension\(s\)"),
        ({"counts": np.array([["1", "2"]])}, r"bad.npz: 'counts' has non-numeric dtype <U1"),
        ({"counts": np.array([[0.0, 1.0], [2.0, np.nan]])}, r"bad.npz: counts\[1, 1\] is NaN"),
        ({"counts": np.array([[[0.0, np.nan]]])}, r"bad.npz: counts\[0, 0, 1\] is NaN"),
        ({"counts": np.array([[0.0, -3.0]])}, r"bad.npz: counts\[0, 1\] is negative \(-3.0\)"),
        (
            {"counts": np.zeros((4, 6)), "adjacency": np.zeros((5, 6))},
            r"bad.npz: adjacency has shape \(5, 6\); expected \(6, 6\) for 6 sectors",
        ),
        ({"counts": np.zeros((4, 2)), "interval_s": np.array(-1.0)}, r"bad.npz: 'interval_s'"),
        ({"counts": np.zeros((4, 2)), "interval_s": np.ones(3)}, r"'interval_s' has shape"),
        ({"counts": np.zeros((4, 2)), "start_time": np.array("soon")}, r"bad.npz: 'start_time'"),
    ],
)
def test_datasets__npz_bad_content_names_file_and_key(
    tmp_path: Path, arrays: dict[str, np.ndarray], pattern: str
) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=pattern):
        load_npz(path)


def test_datasets__npz_corrupt_or_missing_file_names_path(tmp_path: Path) -> None:
    text = tmp_path / "text.npz"
    text.write_text("this is not an archive\n")
    with pytest.raises(ValueError, match=r"text.npz: not an .npz archive \(a NumPy zip\)"):
        load_npz(text)
    good = tmp_path / "good.npz"
    save_npz(_dataset(), good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:60])
    with pytest.raises(ValueError, match=r"truncated.npz: "):
        load_npz(truncated)
    with pytest.raises(ValueError, match=r"missing.npz: cannot read"):
        load_npz(tmp_path / "missing.npz")
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"array.npz: is a .npy array, not an .npz archive"):
        load_npz(npy)


# ----------------------------------------------------------------------------- CSV


def test_datasets__csv_round_trip_bit_for_bit(tmp_path: Path) -> None:
    data = _dataset(T=300, N=5, start_time=np.datetime64("2026-02-01T10:00:00"))
    path = tmp_path / "flow.csv"
    save_csv(data, path)
    lines = path.read_text().splitlines()
    assert lines[0] == "timestamp,sector,count"
    assert lines[1] == f"2026-02-01T10:00:00,0,{int(data.counts[0, 0])}"
    assert len(lines) - 1 < data.counts.size  # sparse: zero rows left out
    back = load_csv(path)
    _assert_same(data, back)
    assert back.name == "flow"


def test_datasets__csv_round_trip_fractional_counts_and_empty_second_frame(
    tmp_path: Path,
) -> None:
    counts = np.zeros((6, 3), dtype=np.float32)
    counts[0] = [0.1, 1 / 3, 0.0]
    counts[4, 2] = np.float32(2.7182817)
    data = TaskFlowDataset("f", counts, interval_s=60.0)
    path = tmp_path / "f.csv"
    save_csv(data, path)
    _assert_same(data, load_csv(path))


def test_datasets__csv_epoch_timestamps_missing_pairs_and_given_sizes(tmp_path: Path) -> None:
    path = tmp_path / "epoch.csv"
    path.write_text("timestamp,sector,count\n1767571200,1,2\n1767571290,0,1\n1767571230.0,1,4\n")
    data = load_csv(path)
    assert data.interval_s == 30.0
    assert data.start_time == np.datetime64("2026-01-05T00:00:00", "s")
    assert data.counts.tolist() == [[0, 2], [0, 4], [0, 0], [1, 0]]
    wide = load_csv(path, interval_s=10.0, num_sectors=4)
    assert wide.counts.shape == (10, 4)
    assert wide.counts[3, 1] == 4.0


def test_datasets__csv_iso_with_z_offset(tmp_path: Path) -> None:
    path = tmp_path / "z.csv"
    path.write_text(
        "timestamp,sector,count\n2026-01-05T01:00:00+01:00,0,1\n2026-01-05T00:00:30Z,0,2\n"
    )
    data = load_csv(path)
    assert data.start_time == np.datetime64("2026-01-05T00:00:00", "s")
    assert data.counts[:, 0].tolist() == [1.0, 2.0]


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        ("", r"data.csv is empty; expected the header 'timestamp,sector,count'"),
        ("time,sector,count\n", r"data.csv line 1: header is 'time,sector,count'"),
        ("timestamp,sector,count\n", r"data.csv has a header but no data rows"),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0\n",
            r"data.csv line 2: expected 3 columns \(timestamp,sector,count\), got 2",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n2026-13-05T00:00:00,0,1\n",
            r"data.csv line 3: timestamp '2026-13-05T00:00:00' is neither ISO 8601",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,a,1\n",
            r"data.csv line 2: sector 'a' is not an integer",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,-1,1\n",
            r"data.csv line 2: sector -1 is negative",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,x\n",
            r"data.csv line 2: count 'x' is not a number",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n2026-01-05T00:00:30,0,nan\n",
            r"data.csv line 3: count 'nan' is not finite",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n2026-01-05T00:00:30,1,-3\n",
            r"data.csv line 3: count '-3' is negative",
        ),
        (
            # Gaps of 30 s and 20 s: the inferred interval is 20 s, and 00:00:30 is off its grid.
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n2026-01-05T00:00:30,0,1\n"
            "2026-01-05T00:00:50,1,1\n",
            r"data.csv line 3: timestamp 2026-01-05T00:00:30 is not on the grid "
            r"2026-01-05T00:00:00 \+ k \* 20.0 s",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n2026-01-05T00:00:30,1,1\n"
            "2026-01-05T00:00:00,0,2\n",
            r"data.csv line 4: duplicate row for \(timestamp 2026-01-05T00:00:00, sector 0\), "
            r"first given on line 2",
        ),
        (
            "timestamp,sector,count\n2026-01-05T00:00:00,0,1\n",
            r"data.csv: a single distinct timestamp; cannot infer interval_s",
        ),
    ],
)
def test_datasets__csv_bad_input_names_file_and_line(
    tmp_path: Path, body: str, pattern: str
) -> None:
    path = tmp_path / "data.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=pattern):
        load_csv(path)


def test_datasets__csv_sector_out_of_given_range(tmp_path: Path) -> None:
    path = tmp_path / "data.csv"
    path.write_text("timestamp,sector,count\n0,0,1\n30,7,1\n")
    with pytest.raises(ValueError, match=r"line 3: sector 7 is out of range for num_sectors=4"):
        load_csv(path, num_sectors=4)


def test_load_csv__rejects_off_grid_timestamp_naming_row(tmp_path: Path) -> None:
    path = tmp_path / "hourly.csv"
    rows = [f"2026-01-05T{h:02d}:00:00,0,{h}" for h in range(6)]
    rows.insert(3, "2026-01-05T02:30:00,1,7")  # line 5 of the file (the header is line 1)
    path.write_text("timestamp,sector,count\n" + "\n".join(rows) + "\n")
    with pytest.raises(
        ValueError,
        match=r"hourly.csv line 5: timestamp 2026-01-05T02:30:00 is not on the grid "
        r"2026-01-05T00:00:00 \+ k \* 3600.0 s \(given as the frame length "
        r"\(--interval-s / interval_s\)\)",
    ):
        load_csv(path, interval_s=3600)


def test_load_csv__one_off_grid_row_without_interval_is_an_error_not_shorter_frames(
    tmp_path: Path,
) -> None:
    path = tmp_path / "hourly.csv"
    rows = [f"2026-01-05T{h:02d}:00:00,0,{h}" for h in range(6)]
    rows.insert(3, "2026-01-05T02:30:00,1,7")
    path.write_text("timestamp,sector,count\n" + "\n".join(rows) + "\n")
    with pytest.raises(
        ValueError,
        match=r"hourly.csv line 5: timestamp 2026-01-05T02:30:00 is off the grid "
        r"2026-01-05T00:00:00 \+ k \* 3600 s that the most common gap between timestamps gives "
        r"\(the smallest gap, 1800 s, would make frames that short\); pass --interval-s SECONDS "
        r"\(interval_s=\) to state the frame length",
    ):
        load_csv(path)
    half_hourly = load_csv(path, interval_s=1800)  # stated: the rows are half-hourly after all
    assert half_hourly.counts.shape == (11, 2) and half_hourly.counts[5, 1] == 7.0


def test_load_csv__off_grid_with_inferred_interval_asks_for_interval_s(tmp_path: Path) -> None:
    path = tmp_path / "data.csv"
    path.write_text("timestamp,sector,count\n0,0,1\n20,0,1\n40,0,1\n70,0,1\n")
    with pytest.raises(
        ValueError,
        match=r"data.csv line 5: timestamp 1970-01-01T00:01:10 is not on the grid "
        r"1970-01-01T00:00:00 \+ k \* 20.0 s \(inferred from the smallest gap between "
        r"timestamps; pass --interval-s SECONDS \(interval_s=\) to state the frame length\)",
    ):
        load_csv(path)


def test_save_csv__round_trip_of_sparse_frames_keeps_the_interval(tmp_path: Path) -> None:
    counts = np.zeros((40, 2), dtype=np.float32)
    counts[[0, 1, 5, 9, 13, 17, 30], 1] = 1.0  # gaps of 4 frames between most non-zero frames
    data = TaskFlowDataset("sparse", counts, interval_s=3600.0)
    path = tmp_path / "sparse.csv"
    save_csv(data, path)
    _assert_same(data, load_csv(path))


def test_datasets__csv_off_grid_with_given_interval(tmp_path: Path) -> None:
    path = tmp_path / "data.csv"
    path.write_text("timestamp,sector,count\n0,0,1\n30,0,1\n")
    with pytest.raises(ValueError, match=r"data.csv line 3: timestamp .* not on the grid"):
        load_csv(path, interval_s=20.0)


# ----------------------------------------------------------------------------- dispatch


def test_datasets__load_dispatches_on_name_and_suffix(tmp_path: Path) -> None:
    data = _dataset(T=20)
    save_npz(data, tmp_path / "a.npz")
    save_csv(data, tmp_path / "a.CSV")
    _assert_same(data, load(str(tmp_path / "a.npz")))
    _assert_same(data, load(tmp_path / "a.CSV"))
    generated = load("synthetic-bb", days=0.5, seed=3)
    assert generated.name == "synthetic-bb" and generated.counts.shape == (1440, 6)


def test_datasets__load_unknown_form_lists_accepted_ones() -> None:
    with pytest.raises(
        ValueError,
        match=r"cannot load 'data.parquet': expected a profile name \(synthetic-bb, "
        r"synthetic-ja, synthetic-tg\), a path ending in .npz, or a path ending in .csv",
    ):
        load("data.parquet")


def test_load__interval_s_for_a_profile_must_be_its_own() -> None:
    with pytest.raises(
        ValueError,
        match=r"^synthetic-bb has frames of 30 s; --interval-s / interval_s=60 disagrees \(it "
        r"states the frame length of a data set file\)$",
    ):
        load("synthetic-bb", interval_s=60.0, days=0.01)
    assert load("synthetic-bb", interval_s=30.0, days=0.01).interval_s == 30.0
