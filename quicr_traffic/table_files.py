"""The on-disk format of episode tables: Parquet (written by pyarrow), and CSV on request.

A run's table and a folder's episode table are Parquet files; the CSV a user asks for
(``quicr-traffic run --csv``, ``quicr-traffic export DIR``) is the same table's
``to_csv(index=False)``, the bytes earlier versions wrote. Columns are encoded by type,
chosen by measurement (docs/performance.md, "Result files"): floats split into byte
streams (``BYTE_STREAM_SPLIT``: their exponent bytes then compress), integers as
deltas (``DELTA_BINARY_PACKED``: occupancy counts take a few bits), text through a
dictionary, every column compressed with zstd. Every value round-trips exactly
(float64 stays float64; pandas' own metadata restores nullable integers and text).

pyarrow is imported inside the functions that use it, so loading a scenario or the
package stays light. This module imports nothing of the package but its errors.
"""

from __future__ import annotations

import functools
import io

import numpy as np
import pandas as pd

from quicr_traffic.errors import DependencyError

#: The compression of every column (zstd at its default level: level 6 gained 1 %, at 2x the time).
COMPRESSION = "zstd"


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as exc:
        raise DependencyError(f"result files are Parquet and need pyarrow ({exc}); pip install pyarrow") from exc
    return pyarrow


def _write(table, sink) -> None:
    """Write an Arrow table to ``sink`` with the encodings of this module."""
    pa = _pyarrow()
    encoding, dictionary = {}, []
    for field in table.schema:
        if pa.types.is_floating(field.type):
            encoding[field.name] = "BYTE_STREAM_SPLIT"
        elif pa.types.is_integer(field.type):
            encoding[field.name] = "DELTA_BINARY_PACKED"
        else:
            dictionary.append(field.name)
    # No column statistics, and no copy of the Arrow schema (with pandas' metadata inside it once
    # more): pandas' own metadata alone restores every dtype these tables use (nullable integers,
    # text). A 30-episode run's file: 8.6 kB with them, 3 kB without.
    with pa.parquet.ParquetWriter(sink, table.schema, compression=COMPRESSION, use_dictionary=dictionary or False,
                                  column_encoding=encoding or None, write_statistics=False,
                                  store_schema=False) as writer:
        writer.write_table(table)
        if table.schema.metadata and b"pandas" in table.schema.metadata:
            writer.add_key_value_metadata({b"pandas": table.schema.metadata[b"pandas"]})


def arrow_table(frame: pd.DataFrame):
    """``frame`` as an Arrow table (without its index): the table ``pyarrow.Table.from_pandas`` makes.

    The columns a run's table holds (numpy numbers; pandas' text and nullable integers, which
    hold Arrow arrays or make them) go to pyarrow directly, under the schema that
    ``from_pandas`` gives an empty table of the same names and dtypes (:func:`_empty_schema`,
    made once per process); ``from_pandas`` inspects every column again for every table (about
    1.4 ms of a run's table). Any other column (object, dates, categories), a name that is not
    text, a repeated name, or an array of another type than that schema's goes through
    ``from_pandas`` itself.
    """
    pa = _pyarrow()
    signature, arrays = [], []
    for name, column in zip(frame.columns, _column_arrays(frame)):
        dtype = column.dtype
        if not isinstance(name, str):
            break
        if isinstance(dtype, np.dtype):
            if dtype.kind not in "biuf":
                break
            arrays.append(pa.array(column, from_pandas=True))  # NaN as null, as from_pandas
        elif isinstance(dtype, pd.CategoricalDtype) or not hasattr(column, "__arrow_array__"):
            break
        else:
            arrays.append(pa.array(column))
        signature.append((name, dtype))
    else:
        schema = _empty_schema(tuple(signature))
        if schema is not None and [array.type for array in arrays] == schema.types:
            return pa.Table.from_arrays(arrays, schema=schema)
    # One thread: for a run's table the thread pool's start-up costs more than it saves (5.5 -> 2.5 ms).
    return pa.Table.from_pandas(frame, preserve_index=False, nthreads=1)


def _column_arrays(frame: pd.DataFrame):
    """Each column's values (a numpy array or a pandas extension array), in column order.

    pandas' own column iterator, when it has one: ``frame.items()`` builds a Series per column,
    which was 0.4 of the 0.7 ms that reading a run table's 17 columns took (0.02 ms this way).
    It is not public API, so another pandas falls back to ``items()``: the same arrays.
    """
    iterate = getattr(frame, "_iter_column_arrays", None)
    if iterate is None:
        return (column.array if not isinstance(column.dtype, np.dtype) else column.to_numpy()
                for _, column in frame.items())
    return iterate()


@functools.lru_cache(maxsize=64)
def _empty_schema(signature: tuple):
    """The schema (with pandas' metadata) ``from_pandas`` gives a table of these ``(name, dtype)``
    columns and no rows; None for repeated names. For these dtypes neither depends on the rows."""
    names = [name for name, _ in signature]
    if len(set(names)) != len(names):
        return None
    empty = pd.DataFrame({name: pd.Series([], dtype=dtype) for name, dtype in signature})
    return _pyarrow().Schema.from_pandas(empty, preserve_index=False)


def table_bytes(frame: pd.DataFrame) -> bytes:
    """The Parquet file of a table, as bytes (what a run file holds)."""
    sink = io.BytesIO()
    _write(arrow_table(frame), sink)
    return sink.getvalue()


def write_arrow(table, sink) -> None:
    """Write an Arrow table (an assembled episode table) to a path or a binary file."""
    _write(table, sink)


def concat_arrow(tables: list):
    """Arrow tables of the same columns as one, in order (no columns for no tables).

    Raises:
        ValueError: their columns' types differ.
    """
    pa = _pyarrow()
    if not tables:
        return pa.table({})
    try:
        return pa.concat_tables(tables)
    except pa.ArrowException as exc:
        raise ValueError(str(exc)) from None


def read_arrow(data: bytes, columns: list[str] | None = None, *, threads: bool = False):
    """The Arrow table of a Parquet file's bytes (only ``columns``, if given).

    ``threads``: decode columns in pyarrow's thread pool (for an assembled episode table); a
    run's small file decodes faster in one thread (1.4 -> 0.8 ms).

    Raises:
        ValueError: the bytes are not a Parquet file, or lack a column asked for.
    """
    pa = _pyarrow()
    try:
        # ParquetFile, not read_table: a dataset's machinery doubles the time of a run's small file.
        return pa.parquet.ParquetFile(pa.BufferReader(data)).read(columns=columns, use_threads=threads)
    except (pa.ArrowException, OSError, KeyError) as exc:
        raise ValueError(f"not a readable Parquet table ({type(exc).__name__}: {exc})") from None


def read_bytes(data: bytes, columns: list[str] | None = None, *, threads: bool = False) -> pd.DataFrame:
    """The table of a Parquet file's bytes, as pandas reads it (``threads``: as :func:`read_arrow`).

    Raises:
        ValueError: as :func:`read_arrow`.
    """
    return read_arrow(data, columns, threads=threads).to_pandas()


def row_count(data: bytes) -> int:
    """Rows of a Parquet file, from its footer alone.

    Raises:
        ValueError: the bytes are not a Parquet file.
    """
    pa = _pyarrow()
    try:
        return pa.parquet.ParquetFile(pa.BufferReader(data)).metadata.num_rows
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"not a readable Parquet table ({type(exc).__name__}: {exc})") from None


def csv_text(frame: pd.DataFrame) -> str:
    """The CSV of a table: the bytes (as text) of the CSV files of earlier versions."""
    return frame.to_csv(index=False)
