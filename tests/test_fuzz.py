"""The fuzz run of the input readers (see tests/fuzzing.py): mutated GLB, glTF,
.cube, .3dl, .hdr, EXR and PNG inputs through the ``ember`` command must each
give a render or a clean exit-2 error, never an internal error, a traceback, a
crash, a hang or a memory blow-up. The harness itself is checked first on a
stand-in command that misbehaves on purpose, so that a run with no failures
means the readers, not a blind harness."""

from __future__ import annotations

import json
import os
import random
import sys
import time

import pytest

from tests import fuzzing

#: Cases per kind in the CI run. 8 kinds x 25 cases plus the reproducers took
#: 15 s at a load average of 7 and 22 s at 8 (6-10 s of it the worker's
#: warm-up: its first render compiles the pipelines) on the two cores shared
#: with other work; the margin to 60 s is for a busier day.
CASES_PER_KIND = 25
RUN_SEED = 0
#: CPU seconds a case may use. A render of the 32x18 seed scene takes 0.05-0.4 s
#: once the worker is warm, a clean error much less, the 256 MB inflate bomb
#: 2 s; CPU time, unlike the wall clock, does not grow with the machine's load.
CASE_TIMEOUT = 10.0

#: Cases the longer runs (benchmarks/fuzz.py) found failing, as (kind, run
#: seed, case): they run in every CI run, ahead of the random ones.
REPRODUCERS = [
    ("glb", 1, 31),  # 5,000 nested arrays in the JSON chunk: RecursionError
    ("glb", 1, 184),  # an accessor's bufferView is -Infinity: OverflowError
    ("gltf", 1, 23),  # componentType -Infinity: OverflowError
    ("gltf", 1, 122),  # a node matrix entry of 1e308: OverflowError
    ("hdr", 1, 25),  # an RLE run past the end of its scanline: ValueError
    ("png", 1, 48),  # an 8-bit PNG claiming 2^31-1 pixels wide: DecompressionBombError
    ("png", 1, 143),  # a chunk length of 0 in an 8-bit PNG: SyntaxError
    ("png", 2, 362),  # an IHDR chunk length of 0: ValueError
    ("strip", 1, 267),  # a byte inserted before IEND in a strip: SyntaxError
    ("gltf", 3, 1818),  # an image's name is a JSON object: AttributeError
    ("glb", 5, 183),  # a rotation component of 1e308: NaN in the shadow fit
]


# -- the harness on a stand-in command ------------------------------------------


def misbehave(argv: list[str]) -> int:
    """A stand-in for ``main`` doing what argv[0] says (run in a worker)."""
    what = argv[0]
    if what == "render":
        return 0
    if what == "clean":
        print("ember: error: input.png: not a PNG file", file=sys.stderr)
        return 2
    if what == "internal":
        print("ember: error: internal: KeyError: 'x'", file=sys.stderr)
        return 1
    if what == "two-lines":
        print("ember: error: a\nember: error: b", file=sys.stderr)
        return 2
    if what == "raise":
        raise ZeroDivisionError("escaped main")
    if what == "sleep":
        time.sleep(60)
    if what == "spin":
        while True:
            pass
    if what == "crash":
        os.abort()
    if what == "memory":
        try:
            bytearray(8 << 30)  # past the worker's 1 GiB budget below
        except MemoryError:
            print("ember: error: internal: MemoryError: ", file=sys.stderr)
            return 1
        return 0
    raise AssertionError(what)


def _case(what: str) -> fuzzing.Case:
    return fuzzing.Case("png", 0, "stand-in", what, {}, [what])


def test_harness_classifies_every_outcome():
    whats = ["render", "clean", "internal", "two-lines", "raise", "spin", "render"]
    whats += ["crash", "render", "memory", "render", "sleep", "render"]
    t0 = time.perf_counter()
    report = fuzzing.run_cases(
        [_case(w) for w in whats],
        timeout=1.0,
        memory=1 << 30,
        entry="tests.test_fuzz:misbehave",
        warm=False,
    )
    got = [(r.case.mutation, r.outcome) for r in report.results]
    expected = {
        "render": "rendered",
        "clean": "clean",
        "internal": "internal",
        "two-lines": "traceback",
        "raise": "traceback",
        "spin": "hang",
        "sleep": "hang",
        "crash": "crash",
        "memory": "memory",
    }
    assert sorted(got) == sorted((w, expected[w]) for w in whats)
    # A worker that hung, crashed or ran out of memory is replaced: the cases
    # after it still run.
    assert report.worker_starts == 5
    assert len(report.failures()) == 7
    # The spin is caught after 1 CPU second; the sleep, which uses none, after
    # WALL_FACTOR wall seconds.
    assert time.perf_counter() - t0 < 60
    spin, sleep = (
        next(r for r in report.results if r.case.mutation == w)
        for w in ("spin", "sleep")
    )
    assert spin.seconds < fuzzing.WALL_FACTOR
    assert fuzzing.WALL_FACTOR <= sleep.seconds < fuzzing.WALL_FACTOR + 2
    assert "ZeroDivisionError: escaped main" in next(
        r.detail for r in report.results if r.case.mutation == "raise"
    )
    assert "signal 6" in next(
        r.detail for r in report.results if r.case.mutation == "crash"
    )


def test_classify():
    def reply(rc, stderr="", exc=None):
        return {"rc": rc, "stderr": stderr, "exc": exc, "seconds": 0.0}

    warn = "ember: warning: texture 0 missing, using a placeholder\n"
    assert fuzzing.classify(reply(0, warn))[0] == "rendered"
    err = "ember: error: a.glb: accessor 3 is out of range\n"
    assert fuzzing.classify(reply(2, warn + err)) == ("clean", err.strip())
    assert fuzzing.classify(reply(2, ""))[0] == "traceback"
    assert fuzzing.classify(reply(2, "ember: error: internal: X: y"))[0] == "traceback"
    assert fuzzing.classify(reply(1, "ember: error: internal: X: y"))[0] == "internal"
    mem = "ember: error: internal: MemoryError: "
    assert fuzzing.classify(reply(1, mem))[0] == "memory"
    assert fuzzing.classify(reply(3, err))[0] == "traceback"
    assert fuzzing.classify(reply(None, "", "RecursionError: x"))[0] == "traceback"


# -- the mutations ------------------------------------------------------------------


@pytest.fixture(scope="module")
def seeds():
    return fuzzing.build_seeds()


def test_cases_are_deterministic_and_mutated(seeds):
    for kind in fuzzing.KINDS:
        a = [fuzzing.make_case(seeds, kind, i, 3) for i in range(12)]
        b = [fuzzing.make_case(seeds, kind, i, 3) for i in reversed(range(12))][::-1]
        assert [c.files for c in a] == [c.files for c in b]
        assert [c.mutation for c in a] == [c.mutation for c in b]
        name = next(n for n in a[0].files if n.startswith("input"))
        originals = {s.data for s in seeds[kind]}
        changed = sum(c.files[name] not in originals for c in a)
        # A mutation can undo itself (a bit flipped in padding is still a change;
        # a line swapped with itself is not): nearly every case differs.
        assert changed >= 10, (kind, changed)
        # Other seeds differ.
        c = fuzzing.make_case(seeds, kind, 0, 4)
        assert (c.mutation, c.files) != (a[0].mutation, a[0].files) or kind == "exr"


def test_glb_seed_round_trips_through_the_packer(seeds, tmp_path):
    import ember

    doc, binary = fuzzing._split_glb(seeds["glb"][0].data)
    path = tmp_path / "repacked.glb"
    path.write_bytes(fuzzing.pack_glb(json.dumps(doc).encode(), binary))
    scene = ember.load(path)
    names = set()

    def walk(nodes):
        for n in nodes:
            names.add(n.name)
            walk(n.children)

    walk(scene.nodes)
    assert {"box", "child", "ground", "sun", "lamp", "spot", "main"} <= names


def test_json_mutations_reach_every_operation(seeds):
    doc, _ = fuzzing._split_glb(seeds["glb"][0].data)
    seen = set()
    for i in range(300):
        desc, text = fuzzing.mutate_json(doc, random.Random(i))
        seen.add(desc.split(" ")[-1] if "nesting" in desc else desc.split(" = ")[0][:6])
        assert isinstance(text, bytes)
    joined = " ".join(sorted(seen))
    for word in ("nesting", "delete", "extens", "access", "nodes/"):
        assert word in joined, (word, joined)


# -- the run --------------------------------------------------------------------------


def test_fuzz_readers(gpu, capsys):
    """Every case gives a render or a clean exit-2 error."""
    del gpu  # only skips the test where there is no adapter at all
    seeds = fuzzing.build_seeds()
    cases = [fuzzing.make_case(seeds, k, i, s) for k, s, i in REPRODUCERS]
    cases += fuzzing.plan(fuzzing.KINDS, CASES_PER_KIND, RUN_SEED)
    report = fuzzing.run_cases(cases, jobs=1, timeout=CASE_TIMEOUT)
    with capsys.disabled():
        print(
            f"\nfuzz: {len(cases)} cases in {report.seconds:.1f} s "
            f"({report.warmup_seconds:.1f} s warming up the worker)"
        )
        print(report.table())
    assert len(report.results) == len(cases)
    counts = report.counts()
    for kind in fuzzing.KINDS:
        # A run of only renders or only errors would mean the mutations miss.
        assert counts[kind]["clean"] > 0, kind
    failures = report.failures()
    assert not failures, f"{len(failures)} failing cases:\n{report.failure_groups()}"
