"""Reads every Parquet file named on the command line with pyarrow and
prints them as JSON: each column's field metadata `unit`, the file's
key-value metadata `units`, and every value of the numeric columns, floats
written by repr so that they read back bit for bit. Run by
tests/pyarrow.rs in the virtual environment scripts/test makes."""

import json
import sys

import pyarrow as pa
import pyarrow.parquet as pq


def column(array):
    """Floats as repr strings, integers as numbers, None for the rest."""
    values = array.to_pylist()
    if pa.types.is_floating(array.type):
        return [repr(float(v)) if v is not None else None for v in values]
    if pa.types.is_integer(array.type):
        return [int(v) if v is not None else None for v in values]
    return None


out = {}
for path in sys.argv[1:]:
    table = pq.read_table(path)
    # The file's key-value metadata (the schema's own is the Arrow
    # schema's, which holds none).
    units = (pq.read_metadata(path).metadata or {}).get(b"units")
    fields = {}
    for field in table.schema:
        unit = (field.metadata or {}).get(b"unit")
        fields[field.name] = {
            "unit": unit.decode() if unit is not None else None,
            "type": str(field.type),
            "values": column(table.column(field.name).combine_chunks()),
        }
    out[path] = {
        "units": units.decode() if units is not None else None,
        "fields": fields,
    }
json.dump(out, sys.stdout)
