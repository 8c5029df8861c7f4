"""The documentation runs as written: the custom-pass tutorial's shader and
Python, its TOML, its error message; the pass-API guide's examples; and every
code block and command of the README."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def blocks(path: Path, lang: str) -> list[str]:
    return [body for kind, body in FENCE.findall(path.read_text()) if kind == lang]


def counted_lines(python: str) -> list[str]:
    """Non-blank, non-comment, non-import lines."""
    out = []
    for line in python.splitlines():
        s = line.strip()
        if not s or s.startswith("#") or s.startswith(("import ", "from ")):
            continue
        out.append(s)
    return out


def _env():
    env = dict(os.environ)
    env.setdefault("XDG_RUNTIME_DIR", "/tmp")
    return env


def _python(script, cwd, timeout):
    """Run ``script`` with this interpreter in ``cwd``; it must succeed."""
    run = subprocess.run(
        [sys.executable, str(script)],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=_env(),
        timeout=timeout,
    )
    assert run.returncode == 0, run.stderr
    return run


def _write_wgsl(doc: Path, where: Path) -> dict[str, str]:
    files = {}
    for body in blocks(doc, "wgsl"):
        name = re.match(r"//\s*([\w.-]+\.wgsl)", body)
        assert name, f"a wgsl block of {doc.name} does not start with // name.wgsl"
        (where / name[1]).write_text(body)
        files[name[1]] = body
    return files


def test_custom_pass_tutorial_runs_as_written(gpu, tmp_path):
    doc = ROOT / "docs" / "custom-pass.md"
    _write_wgsl(doc, tmp_path)
    python = "\n".join(blocks(doc, "python"))
    assert len(counted_lines(python)) <= 10, counted_lines(python)
    script = tmp_path / "tutorial.py"
    script.write_text(python)
    _python(script, tmp_path, timeout=300)
    img = np.asarray(Image.open(tmp_path / "vignette.png"))
    assert img.shape[:2] == (360, 640)
    # The corners are darker than the same frame's without the pass.
    import ember

    plain = ember.Renderer(640, 360).render(ember.demo_scene()).image
    assert img[0, 0, :3].mean() < plain[0, 0, :3].mean() - 20
    assert abs(int(img[180, 320, 0]) - int(plain[180, 320, 0])) <= 1


def test_custom_pass_tutorial_toml_and_error_message(gpu, tmp_path, capsys):
    from ember.cli.main import main

    doc = ROOT / "docs" / "custom-pass.md"
    files = _write_wgsl(doc, tmp_path)
    (tmp_path / "look.toml").write_text(blocks(doc, "toml")[0])
    out = tmp_path / "toml.png"
    args = ["render", "--size", "64x36", "--config", str(tmp_path / "look.toml")]
    assert main([*args, "-o", str(out)]) == 0
    # The message the tutorial quotes, for the error it describes.
    quoted = re.search(r"`(vignette\.wgsl:\d+:\d+: [^`]+)`", doc.read_text())[1]
    line = int(quoted.split(":")[1])
    text = files["vignette.wgsl"].splitlines()
    text[line - 1] = text[line - 1].replace(");", ") +;", 1)
    (tmp_path / "vignette.wgsl").write_text("\n".join(text) + "\n")
    assert main([*args, "-o", str(tmp_path / "broken.png"), "--strict"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / quoted}" in err, err


def test_pass_api_guide_examples_run(gpu, tmp_path):
    doc = ROOT / "docs" / "passes.md"
    _write_wgsl(doc, tmp_path)
    script = tmp_path / "guide.py"
    script.write_text("\n".join(blocks(doc, "python")))
    lines = _python(script, tmp_path, timeout=300).stdout.strip().splitlines()
    assert "depth_tint" in lines[0] and "display_transform" in lines[0]
    assert lines[0].index("depth_tint") < lines[0].index("display_transform")
    assert "blur_x" in lines[1] and "blur_y" in lines[1]
    # The TOML example parses into the same pass.
    from ember.config import load_view

    (tmp_path / "guide.toml").write_text(blocks(doc, "toml")[0])
    view = load_view(tmp_path / "guide.toml")
    assert view.passes[0].pass_name == "depth_tint"
    assert view.passes[0].placement() == ("before", "tonemap")


@pytest.fixture(scope="module")
def readme_dir(tmp_path_factory):
    """A working directory beside which ``../shared`` is the shared assets
    folder, as it is beside the checkout."""
    top = tmp_path_factory.mktemp("readme")
    work = top / "checkout"
    work.mkdir()
    shared = ROOT / ".." / "shared"
    if shared.is_dir():
        (top / "shared").symlink_to(shared.resolve())
    return work


def _shell_env():
    env = _env()
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def _bare_shell_env():
    """The environment of a new terminal: no virtual environment active and no
    ``ember`` anywhere on the PATH, so that only what a README block does
    itself can make ``ember`` a command."""
    env = _env()
    env.pop("VIRTUAL_ENV", None)
    dirs = env.get("PATH", "").split(os.pathsep)
    env["PATH"] = os.pathsep.join(
        d for d in dirs if d and not (Path(d) / "ember").exists()
    )
    return env


def _checkout_venv(where: Path) -> None:
    """``where/.venv`` is the virtual environment ``./dev`` made (this
    interpreter's), as in the checkout after ``./dev demo``."""
    venv = Path(sys.prefix)
    if (
        not (venv / "bin" / "activate").is_file()
        or not (venv / "bin" / "ember").exists()
    ):
        pytest.skip(f"{venv} is not a virtual environment with ember, as ./dev makes")
    link = where / ".venv"
    if not link.exists():
        link.symlink_to(venv, target_is_directory=True)


def test_readme_setup_commands_are_the_ones_that_work():
    readme = ROOT / "README.md"
    first = blocks(readme, "bash")[0]
    commands = [ln.split("#")[0].strip() for ln in first.splitlines()]
    assert commands[:2] == ["./dev demo", "./dev test"]
    assert "./dev test" in (ROOT / ".ci" / "run").read_text()
    run = subprocess.run(
        ["./dev", "demo"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=_shell_env(),
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    img = Image.open(ROOT / "out" / "demo.png")
    assert img.size == (1280, 720)
    # The README's other way to run ember without activating .venv.
    run = subprocess.run(
        ["./dev", "ember", "info", "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=_bare_shell_env(),
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert "adapter" in run.stdout


def test_readme_python_blocks_run(gpu, readme_dir):
    readme = ROOT / "README.md"
    script = readme_dir / "readme.py"
    script.write_text("\n".join(blocks(readme, "python")))
    _python(script, readme_dir, timeout=600)
    for name in ("out.png", "dof.png", "ink.png"):
        assert (readme_dir / name).is_file(), name


def test_readme_commands_run(gpu, readme_dir):
    """Each bash block, pasted whole into a new terminal in the checkout after
    ``./dev demo``, runs: nothing puts ``ember`` on the PATH but the block."""
    readme = ROOT / "README.md"
    shared = readme_dir.parent / "shared"
    _checkout_venv(readme_dir)
    env = _bare_shell_env()
    without_assets = []
    for block in blocks(readme, "bash")[1:]:
        if "../shared/assets" in block and not shared.exists():
            without_assets.append(block)
            continue
        run = subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", block],
            cwd=readme_dir,
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )
        assert run.returncode == 0, f"{block}: {run.stderr}"
    import json

    doc = json.loads((readme_dir / "graph.json").read_text())
    assert all("stage" in p for p in doc["passes"])
    if without_assets:
        pytest.skip("shared test assets not found beside the checkout: the post block")


def test_readme_toml_loads_and_renders(gpu, readme_dir):
    from ember.cli.main import main
    from ember.config import load_view
    from ember.effects.grading import Grade, bake

    readme = ROOT / "README.md"
    cfg = readme_dir / "look.toml"
    cfg.write_text(blocks(readme, "toml")[0])
    bake(Grade(saturation=1.2), size=17).save_cube(readme_dir / "look.cube")
    view = load_view(cfg)
    assert view.passes[0].pass_name == "vignette"
    out = readme_dir / "toml.png"
    assert (
        main(["render", "--config", str(cfg), "--size", "64x36", "-o", str(out)]) == 0
    )
