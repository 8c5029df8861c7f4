"""CI runs on a known adapter; a silent fallback to another one must fail."""

import os

import pytest


def test_expected_adapter(gpu):
    want = os.environ.get("EMBER_EXPECT_ADAPTER")
    if not want:
        pytest.skip("EMBER_EXPECT_ADAPTER not set (./dev test sets it without a GPU)")
    assert want.lower() in gpu.name.lower(), (
        f"tests expected adapter {want!r} but wgpu chose {gpu.name!r}"
    )


def test_timestamps_on_lavapipe(lavapipe):
    # Per-pass GPU timings rely on this; lavapipe has it.
    assert lavapipe.has_timestamps
