"""Shared fixtures of every test (tests/ and the effects' own folders): the GPU
context, asset paths and golden-image comparison.

Golden images live in tests/goldens/ (or an effect's own folder, ``folder=``)
and were rendered on lavapipe; compare with ``assert_golden``. ``pytest
--regenerate-goldens`` rewrites them. On a mismatch the actual image and a diff
image are written to tests/_failures/.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parent
ASSETS = ROOT / ".." / "shared" / "assets"
GOLDENS = ROOT / "tests" / "goldens"
FAILURES = ROOT / "tests" / "_failures"

#: Default tolerance: per-channel difference allowed, and the fraction of pixels
#: that may exceed it.
MAX_DIFF = 5
MAX_FRACTION = 0.001


@pytest.fixture(autouse=True, scope="session")
def _environment_cache(tmp_path_factory):
    """Prefiltered environment maps go to a folder of this test run, not the
    user's cache (a test may still point EMBER_CACHE_DIR elsewhere)."""
    old = os.environ.get("EMBER_CACHE_DIR")
    os.environ["EMBER_CACHE_DIR"] = str(tmp_path_factory.mktemp("ember-cache"))
    yield
    if old is None:
        os.environ.pop("EMBER_CACHE_DIR", None)
    else:
        os.environ["EMBER_CACHE_DIR"] = old


def pytest_addoption(parser):
    parser.addoption(
        "--regenerate-goldens",
        action="store_true",
        help="rewrite tests/goldens/*.png from the current renderer",
    )


def asset(rel: str) -> Path:
    """Path of a shared test asset; skips the test when the assets are absent."""
    p = ASSETS / rel
    if not ASSETS.is_dir():
        pytest.skip(f"shared test assets not found at {ASSETS}")
    if not p.exists():
        pytest.skip(f"shared test asset {rel} not found")
    return p


@pytest.fixture(autouse=True)
def _restore_ember_logger():
    """``ember.cli.main.main`` configures the "ember" logger (level, handler,
    propagation); every test gets it back as it was."""
    import logging

    log = logging.getLogger("ember")
    saved = (log.propagate, log.level, list(log.handlers))
    yield
    log.propagate, level, handlers = saved
    log.setLevel(level)
    log.handlers[:] = handlers


@pytest.fixture(scope="session")
def gpu():
    """The GPU context; fails (not skips) when CI expects an adapter."""
    from ember.gpu import NoAdapterError, get_context

    try:
        return get_context()
    except NoAdapterError as exc:
        if os.environ.get("EMBER_EXPECT_ADAPTER"):
            raise
        pytest.skip(f"no GPU adapter: {exc}")


@pytest.fixture(scope="session")
def lavapipe(gpu):
    """Goldens were rendered on lavapipe; elsewhere they are skipped."""
    if "llvmpipe" not in gpu.name:
        pytest.skip(f"golden images are for lavapipe, this adapter is {gpu.name}")
    return gpu


@pytest.fixture
def assert_golden(request, lavapipe):
    regenerate = request.config.getoption("--regenerate-goldens")

    def check(
        name: str,
        image: np.ndarray,
        *,
        max_diff: int = MAX_DIFF,
        max_fraction: float = MAX_FRACTION,
        folder: Path | None = None,
    ) -> None:
        path = (GOLDENS if folder is None else Path(folder)) / f"{name}.png"
        img = np.asarray(image)[..., :3]
        if regenerate or not path.exists():
            if not regenerate:
                pytest.fail(
                    f"golden {path.name} missing: run pytest --regenerate-goldens"
                )
            path.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(img).save(path)
            return
        ref = np.asarray(Image.open(path).convert("RGB"))
        assert ref.shape == img.shape, f"{name}: size {img.shape} != golden {ref.shape}"
        diff = np.abs(ref.astype(np.int16) - img.astype(np.int16)).max(axis=2)
        bad = float((diff > max_diff).mean())
        if bad > max_fraction:
            FAILURES.mkdir(parents=True, exist_ok=True)
            Image.fromarray(img).save(FAILURES / f"{name}_actual.png")
            vis = np.clip(diff.astype(np.float32) * 8, 0, 255).astype(np.uint8)
            Image.fromarray(vis).save(FAILURES / f"{name}_diff.png")
            pytest.fail(
                f"{name}: {bad:.4%} of pixels differ by more than {max_diff}/255 "
                f"(allowed {max_fraction:.3%}; max diff {int(diff.max())}); "
                f"see {FAILURES}/{name}_diff.png"
            )

    return check


def one_error(code: int, err: str, *needles: str) -> str:
    """The single ``ember: error:`` line a bad input gives (exit 2), holding
    each of ``needles`` and naming the user's path, never a temporary file."""
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    assert lines[0].startswith("ember: error: "), lines[0]
    assert code == 2, f"exit {code}: {lines[0]}"
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    assert ".tmp" not in lines[0], lines[0]
    return lines[0]
