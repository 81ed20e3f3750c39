"""Reads every dataset 58 of the UFF files named on the command line with
pyuff and prints them as JSON: the header fields and every value, floats
written by repr so that they read back bit for bit. Run by tests/pyuff.rs
in the virtual environment scripts/test makes."""

import json
import sys

import pyuff

KEYS = [
    "func_type", "ord_data_type", "num_pts", "abscissa_spacing",
    "abscissa_min", "abscissa_inc", "binary",
    "rsp_ent_name", "rsp_node", "rsp_dir", "ref_ent_name", "ref_node", "ref_dir",
    "abscissa_spec_data_type", "abscissa_len_unit_exp", "abscissa_force_unit_exp",
    "abscissa_axis_lab", "abscissa_axis_units_lab",
    "ordinate_spec_data_type", "ordinate_len_unit_exp", "ordinate_force_unit_exp",
    "ordinate_axis_lab", "ordinate_axis_units_lab",
    "orddenom_spec_data_type", "orddenom_len_unit_exp", "orddenom_force_unit_exp",
    "orddenom_axis_lab", "orddenom_axis_units_lab",
    "id1", "id2",
]


def plain(v):
    """numpy scalars as Python numbers, strings stripped."""
    if hasattr(v, "item"):
        return v.item()
    return v.strip() if isinstance(v, str) else v


def main():
    files = {}
    for path in sys.argv[1:]:
        sets = pyuff.UFF(path).read_sets()
        if isinstance(sets, dict):
            sets = [sets]
        out = []
        for s in sets:
            if s["type"] != 58:
                continue
            d = {k: plain(s[k]) for k in KEYS}
            d["x"] = [float(v) for v in s["x"]]
            data = s["data"]
            d["re"] = [float(v.real) for v in data]
            d["im"] = [float(v.imag) for v in data] if data.dtype.kind == "c" else None
            out.append(d)
        files[path] = out
    json.dump(files, sys.stdout)


main()
