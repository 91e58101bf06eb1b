"""Property-based fuzzing of the dataset readers (see :mod:`tests.data.fuzz_targets`).

Any bytes fed to a reader give a valid result or an EgonemoError naming the file, never
another exception, a MemoryError or a hang. The in-suite run is short (profile ``ci``: 50
derandomised examples per reader and kind of input); ``HYPOTHESIS_PROFILE=long`` or
``benchmarks/fuzz_readers.py --examples N`` runs the same properties for longer.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from .fuzz_targets import TARGETS, Target, profile, run_target

CASES = [(t, kind) for t in TARGETS for kind in t.inputs]


@pytest.mark.parametrize(("target", "kind"), CASES, ids=[f"{t.name}-{k}" for t, k in CASES])
def test_reader_gives_a_result_or_a_named_error(target: Target, kind: str) -> None:
    @profile()
    @given(data=target.inputs[kind])
    def prop(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as folder:
            run_target(target, data, Path(folder))

    prop()


def test_deeply_nested_json_is_a_named_error() -> None:
    # Python's json raises RecursionError past ~1000 levels; bytes fuzzing rarely gets there.
    with tempfile.TemporaryDirectory() as folder:
        for target in TARGETS[1:4]:
            assert run_target(target, b"[" * 100_000, Path(folder)) == "error"


@profile()
@given(st.integers(0, 2**32 - 1), st.integers(0, 2**40))
def test_pcd_header_claims_cost_nothing(uncompressed: int, points: int) -> None:
    # A header that claims terabytes: rejected from the file size, not by allocating.
    from .fuzz_targets import PCD

    header = (
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
        f"POINTS {points}\nDATA binary_compressed\n"
    ).encode()
    body = (10).to_bytes(4, "little") + uncompressed.to_bytes(4, "little") + b"\x00" * 10
    with tempfile.TemporaryDirectory() as folder:
        run_target(PCD, header + body, Path(folder))
