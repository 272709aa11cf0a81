"""Helpers the store tests share: comparing Datasets, reading a call's log."""

import re

import xarray as xr


def same(a: xr.Dataset, b: xr.Dataset) -> None:
    """Identical values, dtypes, coordinates and attributes, except ``history``."""
    a, b = a.copy(), b.copy()
    a.attrs.pop("history")
    b.attrs.pop("history")
    xr.testing.assert_identical(a, b)
    assert {k: v.dtype for k, v in a.variables.items()} == {
        k: v.dtype for k, v in b.variables.items()
    }


def computed_chunks(text: str) -> int:
    """The number of chunks (blocks) the last store call logged it computed."""
    found = re.findall(r"(\d+) chunk\(s\) computed in this call", text)
    assert found, text
    return int(found[-1])
