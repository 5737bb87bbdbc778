"""The episode tables' file format: Parquet that round-trips every value, CSV of the earlier bytes."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import table_files
from quicr_traffic.tables import episode_table, with_point


def _table() -> pd.DataFrame:
    rng = np.random.default_rng(3)
    table = episode_table(model="abstract", algorithm="quicr", drivers=40, seed=2,
                          global_reward=rng.random(50) * 30, optimum=np.full(50, 31.25),
                          occupancy=rng.integers(0, 40, (50, 9)))
    table = with_point(table, (("epsilon", 0.05), ("horizon", 8)))
    table.insert(6, "phase", ["train"] * 45 + ["eval"] * 5)
    table.insert(7, "eval_episode", pd.array([pd.NA] * 45 + list(range(5)), dtype="Int64"))
    table["mean_speed"] = np.r_[np.nan, math.inf, -0.0, 5e-324, rng.standard_normal(46)]
    return table


def test_a_table_round_trips_value_for_value_and_dtype_for_dtype():
    table = _table()
    back = table_files.read_bytes(table_files.table_bytes(table))
    pd.testing.assert_frame_equal(back, table)
    assert list(back.dtypes) == list(table.dtypes)
    assert np.array_equal(back["mean_speed"].to_numpy().view(np.int64), table["mean_speed"].to_numpy().view(np.int64))


@pytest.mark.parametrize("kind", ["run", "plain", "object column", "dates", "number names"])
def test_the_arrow_table_is_the_one_from_pandas_makes(kind):
    # arrow_table hands the columns to pyarrow itself; the table, its pandas metadata and the
    # file must be exactly from_pandas's, and columns it does not know go through from_pandas.
    import pyarrow

    table = _table()
    if kind == "plain":
        table = table.drop(columns=["phase", "eval_episode", "epsilon", "horizon"])
    elif kind == "object column":
        table["note"] = pd.Series([None, 3] * 25, dtype=object)
    elif kind == "dates":
        table["when"] = pd.Timestamp("2026-12-17") + pd.to_timedelta(np.arange(50), unit="s")
    elif kind == "number names":
        table = table.rename(columns={"seed": 7})
    expected = pyarrow.Table.from_pandas(table, preserve_index=False, nthreads=1)
    found = table_files.arrow_table(table)
    assert found.equals(expected, check_metadata=True)
    assert found.schema.metadata == expected.schema.metadata
    if kind != "number names":
        assert table_files.table_bytes(table) == _bytes_from_pandas(expected)


def test_without_pandas_private_column_iterator_the_same_arrays_give_the_same_file(monkeypatch):
    # arrow_table reads the columns through pandas' own iterator where it exists (a private
    # method); a pandas without it goes through items(), and the file must not change.
    table = _table()
    fast = table_files.table_bytes(table)
    assert hasattr(pd.DataFrame, "_iter_column_arrays")
    monkeypatch.delattr(pd.DataFrame, "_iter_column_arrays")
    assert table_files.table_bytes(table) == fast
    pd.testing.assert_frame_equal(table_files.read_bytes(fast), table)


def test_repeated_column_names_are_refused_as_from_pandas_refuses_them():
    table = _table()
    with pytest.raises(ValueError, match="Duplicate column names"):
        table_files.arrow_table(pd.concat([table, table[["seed"]]], axis=1))


def _bytes_from_pandas(table) -> bytes:
    import io

    sink = io.BytesIO()
    table_files.write_arrow(table, sink)
    return sink.getvalue()


def test_its_csv_is_the_csv_of_the_table_itself():
    table = _table()
    assert table_files.csv_text(table_files.read_bytes(table_files.table_bytes(table))) == table.to_csv(index=False)


def test_the_same_table_gives_the_same_bytes_and_the_footer_counts_its_rows():
    table = _table()
    data = table_files.table_bytes(table)
    assert table_files.table_bytes(table.copy()) == data
    assert table_files.row_count(data) == 50
    assert table_files.read_bytes(data, columns=["seed"])["seed"].unique().tolist() == [2]


@pytest.mark.parametrize("data", [b"", b"PAR1", b"a,b\n1,2\n", bytes(range(256)) * 8])
def test_bytes_that_are_no_table_are_a_value_error(data):
    with pytest.raises(ValueError, match="not a readable Parquet table"):
        table_files.row_count(data)
    with pytest.raises(ValueError, match="not a readable Parquet table"):
        table_files.read_bytes(data)


def test_concatenated_tables_keep_their_order_and_none_give_no_columns():
    a, b = _table(), _table().assign(seed=3)
    whole = table_files.concat_arrow([table_files.arrow_table(a), table_files.arrow_table(b)]).to_pandas()
    pd.testing.assert_frame_equal(whole, pd.concat([a, b], ignore_index=True))
    assert table_files.concat_arrow([]).num_columns == 0
    with pytest.raises(ValueError):
        table_files.concat_arrow([table_files.arrow_table(a), table_files.arrow_table(a.assign(seed="x"))])
