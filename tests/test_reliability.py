"""Reliability: bounded memory, all-or-nothing outputs, one-line errors, the first run.

Every malformed input of tests/corpus/ (made by tests/make_corpus.py) must be
refused in one line with exit 2 and nothing written; the inputs a repository
cannot hold (non-UTF-8 and over-long names, dangling links) are made here.
Kills are real signals sent to real processes at random moments.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import autorig_warp as ar
from autorig_warp import memory
from autorig_warp.cli import main, write_fit_folder
from autorig_warp.cli import runtime
from autorig_warp.data import data_path
from autorig_warp.errors import InputError, MemoryLimitError, OutputConflict
from autorig_warp.io.atomic import atomic_folder
from autorig_warp.types import Mesh

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "corpus"
CASES = json.loads((CORPUS / "cases.json").read_text(encoding="utf-8"))
#: What a fit writes into its folder (sorted): the rig twice, the weights, the character.
FIT_FILES = ["character.glb", "rig.bvh", "rig.json", "skin.npz"]
BODY = data_path("dev00_male_avg_T.ply")
ROOT = HERE.parent


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    err_lines = [l for l in err.splitlines() if not l.startswith("autorig: compiling Warp kernels")]
    return rc, out, err_lines


def assert_one_line(rc, err_lines, phrase=""):
    assert rc == 2, (rc, err_lines)
    assert len(err_lines) == 1, err_lines
    assert err_lines[0].startswith("autorig: error:") and "Traceback" not in err_lines[0], err_lines
    assert phrase.lower() in err_lines[0].lower(), (phrase, err_lines[0])


def proc(args, **kw):
    env = {**os.environ, **kw.pop("env", {})}
    return subprocess.run([sys.executable, "-m", "autorig_warp", *map(str, args)], capture_output=True,
                          env=env, **kw)


# -- the corpus ---------------------------------------------------------------

@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_corpus_case_is_refused_in_one_line(case, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    argv = [a.format(corpus=CORPUS, body=BODY, out=work / "out") for a in case["argv"]]
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        rc = exc.code
    err = [l for l in capsys.readouterr().err.splitlines() if not l.startswith("autorig: compiling")]
    assert rc == 2 and len(err) == 1 and case["expect"].lower() in err[0].lower(), err
    assert list(work.iterdir()) == [], "a refused command wrote something"


def test_corpus_is_what_make_corpus_writes():
    sys.path.insert(0, str(HERE))
    try:
        import make_corpus
    finally:
        sys.path.remove(str(HERE))
    assert make_corpus.main(["--check"]) == 0


# -- names and paths a repository cannot hold ----------------------------------

def test_non_utf8_mesh_and_out_names_fit(tmp_path):
    # the names are bytes that are not UTF-8; stdout is strict UTF-8, which
    # cannot print them raw: they are printed escaped
    mesh = os.fsencode(tmp_path) + b"/body\xff.ply"
    with open(mesh, "wb") as f:
        f.write(BODY.read_bytes())
    out = os.fsencode(tmp_path) + b"/fit\xfe"
    p = proc(["fit", os.fsdecode(mesh), "--out", os.fsdecode(out), "-r", "100"], env={"PYTHONIOENCODING": "utf-8:strict"})
    assert p.returncode == 0, p.stderr.decode(errors="replace")
    assert b"Traceback" not in p.stderr and b"\\udcfe" in p.stdout
    assert sorted(os.listdir(out)) == [os.fsencode(n) for n in FIT_FILES]


@pytest.mark.parametrize("where", ["mesh", "out", "out parent"])
def test_over_long_names_are_one_line(tmp_path, capsys, monkeypatch, where):
    monkeypatch.chdir(tmp_path)
    long = "a" * 300
    mesh = tmp_path / f"{long}.ply" if where == "mesh" else BODY
    out = {"mesh": tmp_path / "o", "out": tmp_path / long, "out parent": tmp_path / long / "o"}[where]
    rc, _, err = run(["fit", mesh, "--out", out], capsys)
    assert_one_line(rc, err, "bytes long")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["under a file", "a file", "a dangling link", "under a dangling link"])
def test_bad_out_is_refused_before_the_fit(tmp_path, capsys, monkeypatch, kind):
    (tmp_path / "file").write_text("x")
    os.symlink(tmp_path / "nowhere", tmp_path / "link")
    out = {"under a file": tmp_path / "file" / "o", "a file": tmp_path / "file", "a dangling link": tmp_path / "link",
           "under a dangling link": tmp_path / "link" / "o"}[kind]

    def no_fit(*a, **k):
        raise AssertionError("the fit ran before --out was checked")

    monkeypatch.setattr("autorig_warp.pipeline.fit_rig", no_fit)
    rc, _, err = run(["fit", BODY, "--out", out], capsys)
    assert_one_line(rc, err, str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "link"]


@pytest.mark.parametrize("kind", ["loop", "dangling"])
def test_bad_mesh_links_are_one_line(tmp_path, capsys, kind):
    link = tmp_path / "body.ply"
    os.symlink(link if kind == "loop" else tmp_path / "gone.ply", link)
    rc, _, err = run(["fit", link, "--out", tmp_path / "o"], capsys)
    assert_one_line(rc, err, "symbolic link" if kind == "loop" else "gone.ply")


def test_api_errors_are_input_errors(tmp_path):
    rig = ar.load_rig(data_path("template_rig.bvh"))
    (tmp_path / "folder.json").mkdir()
    huge = Mesh(np.array([[-1e308] * 3, [1e308, 0, 0], [0, 1e308, 0], [0, 0, 1e308]]),
                np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    calls = {
        "fit_rig(device='bogus')": lambda: ar.fit_rig(BODY, device="bogus", resolution=100),
        "save_rig to a folder": lambda: ar.save_rig(rig, tmp_path),
        "save_rig to a folder named .json": lambda: ar.save_rig(rig, tmp_path / "folder.json"),
        "load_rig(None)": lambda: ar.load_rig(None),
        "load_mesh(None)": lambda: ar.load_mesh(None),
        "voxelize on +-1e308": lambda: ar.voxelize(huge, 50),
        "fit_rig(max_memory='lots')": lambda: ar.fit_rig(BODY, max_memory="lots"),
    }
    for what, call in calls.items():
        with pytest.raises(InputError) as info:
            call()
        assert "\n" not in str(info.value), what
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.json"]


# -- memory -------------------------------------------------------------------

def long_box() -> Mesh:
    box = trimesh.creation.box(extents=[12, 0.1, 0.1])
    return Mesh(box.vertices, box.faces, name="long_box")


def test_memory_refusal_comes_before_voxelizing(monkeypatch):
    def no_voxelize(*a, **k):
        raise AssertionError("voxelize ran before the memory check")

    # the module (autorig_warp.voxelize names the function)
    monkeypatch.setattr(sys.modules["autorig_warp.voxelize"], "voxelize", no_voxelize)
    with pytest.raises(MemoryLimitError) as info:
        ar.fit_rig(long_box(), max_memory="8G")
    message = str(info.value)
    assert "18002 x 152 x 152" in message and "limit of 8 GiB" in message, message


def test_memory_refusal_by_the_default_limit_names_the_available_memory(monkeypatch):
    monkeypatch.setattr(memory, "available_bytes", lambda: 2 * 2**30)
    with pytest.raises(MemoryLimitError, match=r"limit of 1.5 GiB \(75% of the 2 GiB available\)"):
        memory.check_fit(long_box(), 150)


@pytest.mark.parametrize("body", ["dev00_male_avg_T", "dev08_male_avg_A"])
@pytest.mark.parametrize("resolution", [100, 150])
def test_voxel_counts_predicted_from_volume_and_area(body, resolution):
    mesh = ar.load_mesh(data_path(body + ".ply"))
    est = memory.estimate_fit(mesh, resolution)
    grid = ar.voxelize(mesh, resolution)
    assert est.shape == grid.shape
    solid, surface = int(grid.solid.sum()), int(grid.surface.sum())
    assert abs(est.solid - solid) < 0.05 * solid, (est.solid, solid)
    assert abs(est.surface - surface) < 0.1 * surface, (est.surface, surface)


REAL = Path(ar.__file__).resolve().parent / "data" / "real"


@pytest.mark.parametrize("name", ["Fox", "MaleBaseMesh", "RiggedFigure", "RiggedSimple"])
def test_voxel_counts_predicted_on_artist_models(name):
    # other topologies: several shells, open parts, a quadruped
    mesh = ar.load_mesh(REAL / f"{name}.ply")
    est = memory.estimate_fit(mesh, 150)
    solid = int(ar.voxelize(mesh, 150, fill="auto").solid.sum())
    assert abs(est.solid - solid) < 0.08 * solid, (name, est.solid, solid)


def test_estimate_counts_bind_and_figures():
    mesh = ar.load_mesh(BODY)
    base = memory.estimate_fit(mesh, 150)
    more = memory.estimate_fit(mesh, 150, figures=True, bind_bones=52)
    assert set(more.stages) == set(base.stages) | {"bind", "figures"}
    assert more.stages["bind"] - base.stages["place"] >= 4 * 52 * base.solid - base.shape[0] * base.shape[1] * base.shape[2] * 2


@pytest.mark.parametrize("text, size", [("8G", 8 * 2**30), ("512M", 512 * 2**20), ("1.5GiB", 3 * 2**29),
                                        ("800MB", 800 * 2**20), (" 2 t ", 2 * 2**40), (2**30, 2**30)])
def test_parse_size(text, size):
    assert memory.parse_size(text) == size


@pytest.mark.parametrize("text", ["8", "lots", "-1G", "0G", "", None, True, "1e999G"])
def test_parse_size_refuses(text):
    with pytest.raises(InputError):
        memory.parse_size(text)


def test_default_limit_is_a_share_of_what_is_available():
    avail = memory.available_bytes()
    assert 0 < memory.default_limit() <= avail


# -- outputs: all or nothing ----------------------------------------------------

def test_force_replaces_the_folder_whole(tmp_path, capsys):
    out = tmp_path / "fit"
    out.mkdir()
    (out / "stale.png").write_text("old")
    rc, _, err = run(["fit", BODY, "--out", out, "-r", 100], capsys)
    assert_one_line(rc, err, "--force")
    assert sorted(p.name for p in out.iterdir()) == ["stale.png"]
    rc, _, err = run(["fit", BODY, "--out", out, "-r", 100, "--force"], capsys)
    assert rc == 0 and err == []
    assert sorted(p.name for p in out.iterdir()) == FIT_FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit"], "staging folders left behind"


def test_a_dead_runs_staging_folder_is_removed_unless_the_caller_cleans_itself(tmp_path):
    from autorig_warp.io.atomic import _staging_prefix

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    out = tmp_path / "fit"
    left = tmp_path / f"{_staging_prefix(out)}{int(dead.stdout)}-abcdef"  # a killed run's leftover
    left.mkdir()
    with atomic_folder(out, clean_stale=False) as tmp:
        (tmp / "a.txt").write_text("a")
    assert left.exists()  # a batch cleans its folder once, not once a mesh
    with atomic_folder(out, force=True) as tmp:
        (tmp / "a.txt").write_text("b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit"]


def test_a_failing_writer_leaves_nothing(tmp_path):
    result = ar.fit_rig(BODY, resolution=100)
    out = tmp_path / "new" / "deeper" / "fit"

    def broken(path):
        path.write_text("half")
        raise InputError("the extra file's writer failed")

    with pytest.raises(InputError, match="writer failed"):
        write_fit_folder(result, out, extra_files={"a.txt": "fine", "b.txt": broken})
    assert list(tmp_path.iterdir()) == [], "the folders made for the output were not removed"
    written = write_fit_folder(result, out, extra_files={"notes/a.txt": "fine", "b.bin": b"\x00"})
    assert [p.relative_to(out).as_posix() for p in written] == ["rig.json", "rig.bvh", "skin.npz", "character.glb",
                                                                      "notes/a.txt", "b.bin"]
    assert (out / "notes" / "a.txt").read_text() == "fine"
    with pytest.raises(InputError, match="relative"):
        write_fit_folder(result, tmp_path / "x", extra_files={"../escape.txt": "no"})


@pytest.mark.parametrize("force", [False, True])
def test_two_runs_on_one_folder_one_wins(tmp_path, force):
    out = tmp_path / "fit"
    if force:
        out.mkdir()
        (out / "old.txt").write_text("old")
    first, second = atomic_folder(out, force=force), atomic_folder(out, force=force)
    a, b = first.__enter__(), second.__enter__()
    (a / "who.txt").write_text("first")
    (b / "who.txt").write_text("second")
    first.__exit__(None, None, None)
    with pytest.raises(OutputConflict, match="another run"):
        second.__exit__(None, None, None)
    assert sorted(p.name for p in out.iterdir()) == ["who.txt"] and (out / "who.txt").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit"]


def test_two_processes_on_one_folder(tmp_path):
    out = tmp_path / "fit"
    runs = [subprocess.Popen([sys.executable, "-m", "autorig_warp", "fit", str(BODY), "--out", str(out), "-r", "100"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    results = [(p.wait(timeout=120), p.stderr.read().decode()) for p in runs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    loser = [err for rc, err in results if rc == 2][0].strip().splitlines()
    assert len(loser) == 1 and ("another run" in loser[0] or "exists" in loser[0]), loser
    assert sorted(p.name for p in out.iterdir()) == FIT_FILES
    ar.load_rig(out / "rig.json"), ar.load_rig(out / "rig.bvh")


SLOW_WRITER = textwrap.dedent("""
    import signal, sys, time
    from autorig_warp.__main__ import _early_interrupt
    signal.signal(signal.SIGINT, _early_interrupt)
    from autorig_warp.cli import runtime
    from autorig_warp.io.atomic import atomic_folder

    def write(args):
        with atomic_folder(sys.argv[1], force=True) as tmp:
            for i in range(40):
                (tmp / f"part{i:02d}.txt").write_text("new")
                time.sleep(0.01)
        return 0

    sys.exit(runtime.run(write, None, verbose=False, program=True))
""")


def old_state(out: Path) -> None:
    out.mkdir()
    (out / "old.txt").write_text("old")


def state(out: Path) -> str:
    names = sorted(p.name for p in out.iterdir())
    if names == ["old.txt"]:
        return "old"
    if names == [f"part{i:02d}.txt" for i in range(40)] and all(p.read_text() == "new" for p in out.iterdir()):
        return "new"
    if names == FIT_FILES:
        ar.load_rig(out / "rig.json"), ar.load_rig(out / "rig.bvh")
        return "new"
    return f"mixed: {names}"


def test_kills_at_random_moments_leave_old_or_new(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(SLOW_WRITER)
    rng = np.random.default_rng(7)
    seen = set()
    for trial in range(8):
        out = tmp_path / f"out{trial}"
        old_state(out)
        p = subprocess.Popen([sys.executable, str(script), str(out)], stderr=subprocess.PIPE, cwd=ROOT)
        # from 0.25 s: the interpreter's own start-up (site, up to ~0.2 s on a
        # loaded machine) is not ours to guard; from the first line of
        # autorig_warp.__main__ on, it is
        time.sleep(rng.uniform(0.25, 1.2))
        sig = (signal.SIGKILL, signal.SIGINT)[trial % 2]
        p.send_signal(sig)
        rc = p.wait(timeout=60)
        err = p.stderr.read().decode()
        assert "Traceback" not in err, err
        if sig == signal.SIGINT and rc != 0:
            assert rc == 130 and err.strip().splitlines() == ["autorig: interrupted; nothing written"], (rc, err)
        now = state(out)
        assert now in ("old", "new"), now
        seen.add(now)
    assert seen  # which states were hit depends on timing; each one is complete


def test_kills_of_real_fits_leave_old_or_new(tmp_path):
    rng = np.random.default_rng(11)
    out = tmp_path / "fit"
    old_state(out)
    for trial, sig in enumerate((signal.SIGINT, signal.SIGKILL, signal.SIGINT)):
        p = subprocess.Popen([sys.executable, "-m", "autorig_warp", "fit", str(BODY), "--out", str(out), "-r", "100",
                              "--force"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
        time.sleep(rng.uniform(0.3, 2.5))
        p.send_signal(sig)
        rc = p.wait(timeout=120)
        err = p.stderr.read().decode()
        assert "Traceback" not in err, err
        assert rc in (0, -signal.SIGKILL, 130), (rc, err)
        assert state(out) in ("old", "new")
    # a later run cleans up what killed runs left beside the folder
    p = proc(["fit", BODY, "--out", out, "-r", "100", "--force"])
    assert p.returncode == 0 and state(out) == "new"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["fit"]


def test_swallowed_ctrl_c_during_start_up_is_honoured():
    # trimesh's import catches BaseException around optional imports: a
    # Ctrl-C there must still stop the command
    try:
        try:
            runtime._on_sigint(signal.SIGINT, None)
        except BaseException:
            pass
        with pytest.raises(KeyboardInterrupt):
            runtime.check_interrupted()
    finally:
        runtime._interrupted = False


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "autorig: interrupted; nothing written"),
                                             (signal.SIGTERM, 143, "autorig: terminated; nothing written")])
@pytest.mark.parametrize("delay", [0.3, 0.9])
def test_interrupt_is_one_line_and_its_exit_code(tmp_path, sig, code, line, delay):
    # 0.3 s: during start-up (imports, trimesh's among them); 0.9 s: later. (A
    # signal in the interpreter's own first ~0.1 s, before any of our code
    # runs, gets Python's traceback: not ours to guard.)
    p = subprocess.Popen([sys.executable, "-m", "autorig_warp", "fit", str(BODY), "--out", str(tmp_path / "o"),
                          "-r", "200"], stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    time.sleep(delay)
    p.send_signal(sig)
    rc = p.wait(timeout=120)
    err = p.stderr.read().decode()
    assert "Traceback" not in err
    if rc != 0:  # a fast machine may have finished
        assert rc == code and err.strip().splitlines()[-1] == line, err
        assert list(tmp_path.iterdir()) == []


# -- the first run and the help -------------------------------------------------

def test_help_gives_the_resolution_range_and_version(capsys):
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "16-1024" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"autorig {ar.__version__}"


def test_help_imports_no_heavy_module():
    # the signal handlers go in before numpy is imported; the help needs no Warp, trimesh or scipy
    code = ("import sys, autorig_warp.cli as c; print('numpy' in sys.modules); c.build_parser().format_help(); "
            "print(sorted(m for m in ('warp', 'trimesh', 'scipy', 'pyvista') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "[]"]


def test_first_run_says_it_compiles_and_nothing_else(tmp_path):
    env = {"WARP_CACHE_PATH": str(tmp_path / "cache")}
    grid = tmp_path / "g.npz"
    first = proc(["voxelize", BODY, "-r", "20", "--out", grid], env=env, text=True)
    assert first.returncode == 0, first.stderr
    lines = first.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("autorig: compiling Warp kernels (first run only, cached in "), lines
    again = proc(["voxelize", BODY, "-r", "20", "--out", grid], env=env, text=True)
    assert again.returncode == 0 and again.stderr == "", again.stderr
    verbose = proc(["voxelize", BODY, "-r", "20", "--out", grid, "--verbose"], env=env, text=True)
    assert "Module autorig_warp.kernels.voxel" in verbose.stdout + verbose.stderr
