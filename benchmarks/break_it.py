"""Break the code on purpose, one break at a time, and check the tests notice.

Each entry of :data:`BREAKS` names a claim, the exact source text that makes it
true, a replacement that makes it false, and the tests that should fail. For
each one the script copies the working tree (tracked and untracked, not
ignored files) into a temporary folder, applies the replacement there (never in
place), runs the named tests against the copy and reports the break *caught*
(the tests failed), *MISSED* (they passed), or *stale* (the old text is no
longer in the file exactly once: the entry needs updating).

Usage::

    python benchmarks/break_it.py                 # every break
    python benchmarks/break_it.py --list          # the ids and what they break
    python benchmarks/break_it.py --only tonemap  # ids containing "tonemap"
    python benchmarks/break_it.py --no-baseline   # skip the unbroken run

First the named tests run on an unbroken copy (the baseline): a break only
counts as caught when the same tests pass without it. Exit status: 0 when every
break was caught, 1 when any was missed or stale, 2 when the baseline failed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Break:
    """One deliberate break: ``edits`` are ``(file, exact old text, new text)``
    (files relative to the repository root; each old text must occur exactly
    once), ``tests`` the pytest arguments (files or node ids) that must fail."""

    id: str
    description: str
    edits: tuple[tuple[str, str, str], ...]
    tests: tuple[str, ...]


def _light_grid_every_other() -> str:
    """common/light_grid.wgsl with its cluster-list loop stepping by two, to
    inline into the visibility resolve shader only (the other grid paths keep
    the shared file)."""
    text = (ROOT / "src/ember/shaders/common/light_grid.wgsl").read_text()
    return text.replace(
        "for (var i = 0u; i < n; i++) {", "for (var i = 0u; i < n; i += 2u) {"
    )


TONEMAP_WGSL = "src/ember/effects/tonemap/tonemap.wgsl"
TONEMAP_REF = "src/ember/reference/tonemap.py"
RENDERER = "src/ember/renderer.py"
FRAME_POST = "src/ember/frame/post.py"
PATH_TESTS = ("tests/paths/test_agreement.py",)

BREAKS: tuple[Break, ...] = (
    Break(
        "aces-glow-half",
        "ACES RRT glow gain halved in the shader and its numpy twin",
        (
            (
                TONEMAP_WGSL,
                "glow_fwd(rgb_to_yc(aces), 0.05 * s, 0.08)",
                "glow_fwd(rgb_to_yc(aces), 0.025 * s, 0.08)",
            ),
            (
                TONEMAP_REF,
                "_glow_fwd(_rgb_to_yc(aces), 0.05 * s, 0.08)",
                "_glow_fwd(_rgb_to_yc(aces), 0.025 * s, 0.08)",
            ),
        ),
        ("tests/effects/test_tonemap.py",),
    ),
    Break(
        "bloom-sanitize-65504",
        "bloom sanitizer writes 65504 instead of 0 for NaN/Inf",
        (
            (
                "src/ember/effects/bloom/sanitize.wgsl",
                "select(c, vec4f(0.0), bad)",
                "select(c, vec4f(65504.0), bad)",
            ),
        ),
        ("tests/effects/test_bloom.py", "tests/test_post.py"),
    ),
    Break(
        "camera-name-first-pose",
        "--camera NAME renders from the first camera's pose (name reported right)",
        (
            (
                RENDERER,
                "if node.name == camera or cam.name == camera:\n"
                "                return CameraSpec(np.linalg.inv(world),",
                "if node.name == camera or cam.name == camera:\n"
                "                return CameraSpec(np.linalg.inv(cams[0][2]),",
            ),
        ),
        ("tests/test_flags.py", "tests/cli/test_cli.py"),
    ),
    Break(
        "gpu-timing-off",
        "GPU timings never recorded (the renderer never asks the timer)",
        (
            (
                RENDERER,
                "timing = self.view.gpu_timing and svc.timer.enabled",
                "timing = False",
            ),
        ),
        ("tests/frame/test_timing.py", "tests/test_bench.py"),
    ),
    Break(
        "gpu-timer-no-queries",
        "GPU timer hands out no timestamp writes",
        (
            (
                "src/ember/gpu/resources.py",
                "if not self.enabled or len(self._owners) >= self.capacity:",
                "if True:",
            ),
        ),
        ("tests/frame/test_timing.py", "tests/test_bench.py"),
    ),
    Break(
        "view-exposure-ignored",
        "View.exposure ignored by the renderer",
        ((FRAME_POST, "    ev = view.exposure\n", "    ev = 0.0\n"),),
        ("tests/test_flags.py", "tests/effects/test_view_post.py"),
    ),
    Break(
        "view-tonemap-ignored",
        "View.tonemap ignored by the renderer",
        (
            (
                FRAME_POST,
                "    tonemap = view.tonemap\n",
                '    tonemap = "aces_hill"\n',
            ),
        ),
        ("tests/test_flags.py", "tests/effects/test_view_post.py"),
    ),
    Break(
        "view-grading-space-ignored",
        "View.grading ignored: the LUT always applies in ACEScct",
        (
            (
                FRAME_POST,
                "        grading=view.grading if lut is None"
                " else view.grading.for_lut(lut),\n",
                '        grading=dataclasses.replace(view.grading, space="acescct"),\n',
            ),
        ),
        ("tests/test_flags.py", "tests/effects/test_view_post.py"),
    ),
    Break(
        "cli-exposure-ignored",
        "`ember render --exposure` ignored",
        (
            (
                "src/ember/cli/main.py",
                '    for key in ("path", "exposure", "tonemap", "lut"):\n',
                '    for key in ("path", "tonemap", "lut"):\n',
            ),
        ),
        ("tests/test_flags.py",),
    ),
    Break(
        "post-lut-space-ignored",
        "`ember post --lut-space` ignored",
        (
            (
                "src/ember/cli/main.py",
                "grading = Grading(space=args.lut_space)",
                "grading = Grading()",
            ),
        ),
        ("tests/test_flags.py", "tests/test_post.py"),
    ),
    Break(
        "shadows-none-ignored",
        "View.shadows=None still draws shadows (the sun keeps its shadow map)",
        (
            (
                "src/ember/view.py",
                "        if self.shadows is not None and not isinstance(",
                "        if self.shadows is None:\n"
                "            object.__setattr__(self, 'shadows', Shadows())\n"
                "        if self.shadows is not None and not isinstance(",
            ),
        ),
        ("tests/test_flags.py",),
    ),
    Break(
        "local-shadow-unread",
        "spot and point lights ignore their atlas tiles (lit as if unshadowed)",
        (
            (
                "src/ember/shaders/common/lighting.wgsl",
                "atten *= local_shadow(light, p);",
                "atten *= 1.0;",
            ),
        ),
        ("tests/paths/test_local_shadows.py", "tests/reference/test_shadows.py"),
    ),
    Break(
        "local-shadow-budget-silent",
        "lights beyond Shadows.local_budget are dropped without being counted",
        (
            (
                "src/ember/paths/local_shadows.py",
                '"local_shadows_dropped": len(plan.dropped)',
                '"local_shadows_dropped": 0',
            ),
        ),
        ("tests/paths/test_local_shadows.py",),
    ),
    Break(
        "local-shadow-cube-faces-swapped",
        "a point light's +X and -X cube faces are read the wrong way round",
        (
            (
                "src/ember/shaders/common/local_shadow.wgsl",
                "index += select(1u, 0u, from_light.x > 0.0);",
                "index += select(0u, 1u, from_light.x > 0.0);",
            ),
        ),
        ("tests/reference/test_shadows.py",),
    ),
    Break(
        "gltf-cast-shadows-ignored",
        "a glTF light's extras.cast_shadows is not read",
        (("src/ember/scene/gltf.py", "                cast_shadows=cast,\n", ""),),
        ("tests/scene/test_gltf_input.py",),
    ),
    # -- the rendering paths (tests/paths/) ------------------------------------------
    Break(
        "forward-224-lights",
        "forward path shades only the first 224 lights (of the demo's 256)",
        (
            (
                "src/ember/shaders/common/lights_all.wgsl",
                "let n = min(frame.counts.x, arrayLength(&lights));",
                "let n = min(frame.counts.x, 224u);",
            ),
        ),
        (*PATH_TESTS, "tests/paths/test_forward.py"),
    ),
    Break(
        "clustered-half-radius",
        "cluster light assignment culls with half the light's range",
        (
            (
                "src/ember/paths/lightgrid/cluster_culling.wgsl",
                "let r = light.position_range.w;",
                "let r = 0.5 * light.position_range.w;",
            ),
        ),
        (*PATH_TESTS, "tests/paths/test_clustered.py"),
    ),
    Break(
        "clustered-half-radius-and-twin",
        "cluster culling with half the light's range, in the shader and its CPU twin",
        (
            (
                "src/ember/paths/lightgrid/cluster_culling.wgsl",
                "let r = light.position_range.w;",
                "let r = 0.5 * light.position_range.w;",
            ),
            (
                "src/ember/paths/lightgrid/clusters.py",
                "r = lv[:, 3] + margin * (lv[:, 3] + np.linalg.norm(c, axis=1))",
                "r = 0.5 * lv[:, 3] + margin * (lv[:, 3] + np.linalg.norm(c, axis=1))",
            ),
        ),
        (*PATH_TESTS, "tests/paths/test_clustered.py"),
    ),
    Break(
        "visibility-every-other-light",
        "visibility path shades every other light of its cluster lists",
        (
            (
                "src/ember/paths/visibility/resolve.wgsl",
                "#include <common/light_grid.wgsl>\n",
                _light_grid_every_other(),
            ),
        ),
        (*PATH_TESTS, "tests/paths/test_visibility.py"),
    ),
    Break(
        "lights-capped-1024",
        "the scene's light list capped at 1024 lights (4096 are claimed)",
        (
            (
                "src/ember/paths/scene_gpu.py",
                "self.lights = unbounded + bounded",
                "self.lights = (unbounded + bounded)[:1024]",
            ),
        ),
        ("tests/paths/test_all_paths.py", "tests/paths/test_clustered.py"),
    ),
    Break(
        "png16-read-at-8-bits",
        "16-bit PNG samples rounded to 8 bits (50/65535 reads as 0)",
        (
            (
                "src/ember/imageio.py",
                "    out = px.astype(np.float32)\n",
                "    out = (px // 257 * 257 if px.dtype == np.uint16 else px)"
                ".astype(np.float32)\n",
            ),
        ),
        ("tests/test_imageio.py",),
    ),
    Break(
        "bloom-branch-on-uniform",
        "bloom's composite branches on its energy flag, a uniform, at run time "
        "(lavapipe then compiles a shader copy at every bind: 1 MB a frame)",
        (
            (
                "src/ember/effects/bloom/bloom.wgsl",
                "    let rgb = c.rgb + k * (bloom - params.mix.y"
                " * bright_pass(c.rgb));\n",
                "    var rgb = c.rgb + k * bloom;\n"
                "    if (params.mix.y > 0.5) {"
                " rgb = c.rgb + k * (bloom - bright_pass(c.rgb)); }\n",
            ),
        ),
        ("tests/test_soak.py",),
    ),
)


# Folders left out of a copy of a tree that is not a git checkout (a copy made
# by this script, say): caches and build outputs.
_SKIP_DIRS = {
    ".git",
    ".venv",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    "_failures",
}


def _tree_files(root: Path) -> list[str]:
    """The files of the working tree: git's tracked and untracked-not-ignored
    files, or every file but caches outside a git checkout."""
    p = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root,
        capture_output=True,
    )
    if p.returncode == 0:
        names = p.stdout.decode().split("\0")
        return [n for n in names if n and (root / n).is_file()]
    out = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [
            d for d in dirs if d not in _SKIP_DIRS and not d.endswith(".egg-info")
        ]
        rel = Path(folder).relative_to(root)
        out += [str(rel / f) for f in files]
    return out


def copy_tree(dest: Path) -> Path:
    """Copy the working tree into ``dest/ember``; link ``dest/shared`` to the
    shared assets beside the repository when they exist (tests find them at
    ``../shared``). Returns the copy's root."""
    root = dest / "ember"
    for rel in _tree_files(ROOT):
        target = root / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)
    shared = ROOT.parent / "shared"
    if shared.is_dir():
        (dest / "shared").symlink_to(shared.resolve(), target_is_directory=True)
    return root


def apply(root: Path, brk: Break) -> str | None:
    """Apply ``brk`` in the copy at ``root``; a reason when it does not apply."""
    for rel, old, new in brk.edits:
        path = root / rel
        if not path.is_file():
            return f"{rel} not found"
        text = path.read_text()
        n = text.count(old)
        if n != 1:
            return f"{rel}: the old text occurs {n} times (expected once)"
        path.write_text(text.replace(old, new))
    return None


def run_tests(root: Path, tests, timeout: float) -> tuple[int, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(root / "src"), *filter(None, [env.get("PYTHONPATH")])]
    )
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider"]
    cmd += ["-rfE", "--no-header", *tests]
    try:
        p = subprocess.run(
            cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return -1, "timed out"
    return p.returncode, p.stdout + p.stderr


def _first_failure(output: str) -> str:
    for line in output.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            return line.split(" - ")[0].split(" ", 1)[1]
    lines = [x for x in output.strip().splitlines() if x.strip()]
    return lines[-1] if lines else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="TEXT",
        help="run the breaks whose id contains TEXT (repeatable)",
    )
    ap.add_argument("--list", action="store_true", help="list the breaks and exit")
    ap.add_argument(
        "--no-baseline",
        action="store_true",
        help="do not run the named tests on an unbroken copy first",
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=1800.0,
        help="seconds per test run (default 1800)",
    )
    args = ap.parse_args(argv)
    breaks = [b for b in BREAKS if not args.only or any(t in b.id for t in args.only)]
    if args.list:
        for b in breaks:
            print(f"{b.id:<30} {b.description}\n{'':<30} tests: {' '.join(b.tests)}")
        return 0
    if not breaks:
        print(f"break_it: no break id contains {args.only}", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory(prefix="ember-break-") as tmp:
        if not args.no_baseline:
            tests = list(dict.fromkeys(t for b in breaks for t in b.tests))
            root = copy_tree(Path(tmp) / "baseline")
            t0 = time.perf_counter()
            rc, out = run_tests(root, tests, args.timeout)
            print(
                f"baseline ({time.perf_counter() - t0:.0f} s): "
                f"{'pass' if rc == 0 else 'FAIL'}: {' '.join(tests)}"
            )
            if rc != 0:
                print(out[-4000:])
                print(
                    "break_it: the tests fail without any break; fix that first",
                    file=sys.stderr,
                )
                return 2
        for i, b in enumerate(breaks):
            root = copy_tree(Path(tmp) / f"break{i}")
            why = apply(root, b)
            t0 = time.perf_counter()
            if why is not None:
                result, detail = "stale", why
            else:
                rc, out = run_tests(root, b.tests, args.timeout)
                if rc == 0:
                    result, detail = "MISSED", "the tests passed"
                elif rc == 1:
                    result, detail = "caught", _first_failure(out)
                else:
                    result, detail = f"error (rc {rc})", _first_failure(out)
            secs = time.perf_counter() - t0
            rows.append((b.id, result, secs, detail))
            print(f"{b.id:<30} {result:<8} {secs:6.0f} s  {detail}", flush=True)
            shutil.rmtree(root, ignore_errors=True)
    print()
    print(f"{'break':<30} {'result':<8}")
    for bid, result, _, _ in rows:
        print(f"{bid:<30} {result:<8}")
    caught = sum(r[1] == "caught" for r in rows)
    print(f"\n{caught} of {len(rows)} breaks caught")
    return 0 if caught == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
