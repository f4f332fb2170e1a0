"""fit_many: every outcome recorded, resume after a kill, Ctrl-C, the Dask path."""

import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from autorig_warp.batch import MANIFEST, fit_many, read_manifest
from autorig_warp.batch.manifest import assign_names, expand_inputs, plan, settings_hash
from autorig_warp.data import BODIES, data_path
from autorig_warp.errors import InputError
from autorig_warp.io.rig import load_rig

# the smallest resolution at which all three bundled bodies are fitted
R = 80
NON_HUMANOID = Path(__file__).resolve().parents[1] / "autorig_warp" / "data" / "real" / "RiggedSimple.ply"


def bodies_folder(folder: Path, copies: int = 1) -> list:
    """The bundled bodies (with their truth JSON) copied ``copies`` times."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for k in range(copies):
        for body in BODIES:
            name = body if copies == 1 else f"{body}_{k}"
            shutil.copy(data_path(body + ".ply"), folder / f"{name}.ply")
            shutil.copy(data_path(body + ".json"), folder / f"{name}.json")
            names.append(name)
    return names


def latest_rows(out: Path) -> dict:
    return {r["name"]: r for r in read_manifest(out / MANIFEST) if "status" in r}


def assert_consistent(out: Path) -> None:
    """Every line parses, every ok row's folder is complete, nothing half-written."""
    lines = (out / MANIFEST).read_text().splitlines()
    assert all(isinstance(json.loads(line), dict) for line in lines if line), lines
    assert not [p.name for p in out.iterdir() if p.is_dir() and p.name.startswith(".")]  # no staging folder
    for name, row in latest_rows(out).items():
        if row["status"] == "ok":
            assert load_rig(out / name / "rig.json").names == load_rig(out / name / "rig.bvh").names
    for p in out.iterdir():
        if p.is_dir():  # what one `autorig fit` writes, skin weights included
            assert {f.name for f in p.iterdir()} == {"rig.json", "rig.bvh", "skin.npz", "character.glb"}, p


# ---------------------------------------------------------------------------
# inputs, names, settings, plan


def test_expand_inputs_folders_globs_and_errors(tmp_path):
    bodies_folder(tmp_path / "a")
    (tmp_path / "a" / "notes.txt").write_text("not a mesh")
    found = expand_inputs([tmp_path / "a", str(tmp_path / "a" / "*.ply")])
    assert [p.stem for p in found] == sorted(BODIES)  # the glob repeats the folder: each once
    with pytest.raises(InputError, match="no such file or folder"):
        expand_inputs([tmp_path / "missing.ply"])
    with pytest.raises(InputError, match="no mesh files"):
        expand_inputs([str(tmp_path / "a" / "*.obj")])


def test_names_unique_and_stable(tmp_path):
    paths = [tmp_path / "x" / "body.ply", tmp_path / "y" / "body.ply", tmp_path / "other.ply"]
    named = assign_names(paths)
    names = [n for n, _ in named]
    assert len(set(names)) == 3 and names[2] == "other" and all(n.startswith("body-") for n in names[:2])
    assert assign_names(paths) == named


def test_settings_hash_defaults_and_changes():
    from autorig_warp.batch.driver import _settings

    base = settings_hash(_settings(None, {}))
    assert settings_hash(_settings(None, {"resolution": 150, "method": "articulated"})) == base
    assert settings_hash(_settings(None, {"resolution": 151})) != base
    assert settings_hash(_settings(data_path("template_rig.json"), {})) != base
    with pytest.raises(InputError, match="unknown fit option"):
        _settings(None, {"resolutoin": 100})


def test_manifest_reader_skips_a_partial_last_line(tmp_path):
    path = tmp_path / MANIFEST
    path.write_text('{"name": "a", "status": "ok"}\n{"name": "b", "sta')
    assert read_manifest(path) == [{"name": "a", "status": "ok"}]


def test_plan_rules(tmp_path):
    from autorig_warp.batch.work import file_digest

    mesh = tmp_path / "m.ply"
    mesh.write_bytes(b"ply\n")
    (tmp_path / "out" / "m").mkdir(parents=True)
    named = [("m", mesh)]

    def row(status, **kw):
        return {"m": {"name": "m", "input": str(mesh), "status": status, "settings_hash": "S",
                      **file_digest(mesh), **kw}}

    def todo(latest, **kw):
        return [n for n, _ in plan(named, latest, tmp_path / "out", "S", **kw)[0]]

    assert todo({}) == ["m"]
    assert todo(row("ok")) == ["m"]  # its folder is empty: redo
    for f in ("rig.json", "rig.bvh", "skin.npz", "character.glb"):
        (tmp_path / "out" / "m" / f).write_text("x")
    assert todo(row("ok")) == [] and todo(row("refused")) == [] and todo(row("failed")) == []
    assert todo(row("failed"), retry_failed=True) == ["m"] and todo(row("timed_out"), retry_failed=True) == ["m"]
    assert todo(row("refused"), retry_failed=True) == []
    assert todo(row("ok"), force=True) == ["m"]
    assert todo({"m": {**row("ok")["m"], "settings_hash": "T"}}) == ["m"]
    stale = row("ok")
    mesh.write_bytes(b"ply\nchanged\n")
    assert todo(stale) == ["m"]
    os.utime(mesh, ns=(1, 1))  # a new stat but the content of the row: hashed again, still done
    assert todo(row("ok", mtime_ns=2)) == []


def test_a_batch_folder_is_what_one_fit_writes(tmp_path):
    from autorig_warp.batch import fit_one
    from autorig_warp.cli.fitfolder import write_fit_folder
    from autorig_warp.pipeline import fit_rig

    body = data_path(BODIES[0] + ".ply")
    row = fit_one(body, tmp_path / "batch", {"rig": None, "resolution": R})
    write_fit_folder(fit_rig(body, resolution=R), tmp_path / "one")
    assert row["status"] == "ok" and row["content_hash"].startswith("sha256:")
    for f in ("rig.bvh", "character.glb"):
        assert (tmp_path / "batch" / f).read_bytes() == (tmp_path / "one" / f).read_bytes(), f
    docs = [json.loads((tmp_path / d / "rig.json").read_text()) for d in ("batch", "one")]
    timings = [d.pop("timings_s") for d in docs]  # wall times: the only part that differs
    assert timings[0].keys() == timings[1].keys() and docs[0] == docs[1]


def test_joint_error_by_role_against_an_artist_rig(tmp_path):
    from autorig_warp.batch import fit_one

    # MaleBaseMesh.json is the artist's skeleton (other joint names, a recorded height)
    artist = NON_HUMANOID.with_name("MaleBaseMesh.ply")
    err = fit_one(artist, tmp_path / "m", {"rig": None, "resolution": R})["joint_error"]
    assert err["matched"] == "roles" and err["roles"] >= 12 and 0 < err["mean_pct"] < 8, err


# ---------------------------------------------------------------------------
# a batch of every kind of input


def test_every_outcome_recorded_and_resume(tmp_path):
    good = bodies_folder(tmp_path / "in")
    shutil.copy(NON_HUMANOID, tmp_path / "in" / "RiggedSimple.ply")
    (tmp_path / "in" / "corrupt.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 9\nend_header\n1 2\n")
    # a read that never returns, as on a hung network file system
    slow = tmp_path / "slow.ply"
    os.mkfifo(slow)
    out = tmp_path / "out"
    summary = fit_many([slow, tmp_path / "in"], out=out, jobs=2, timeout=5, progress=False, resolution=R)

    rows = latest_rows(out)
    assert set(rows) == set(good) | {"RiggedSimple", "corrupt", "slow"}
    for name in good:
        assert rows[name]["status"] == "ok" and rows[name]["reason"] is None, rows[name]
        err = rows[name]["joint_error"]
        assert err["truth"] == f"{name}.json" and err["matched"] == "names" and 0 < err["core_mean_pct"] < 5, err
        assert {"voxelize", "thin", "place", "write", "total"} <= set(rows[name]["timings_s"])
        assert rows[name]["content_hash"].startswith("sha256:") and rows[name]["worker"]
    assert rows["RiggedSimple"]["status"] == "refused" and "not a humanoid" in rows["RiggedSimple"]["reason"]
    assert rows["corrupt"]["status"] == "failed" and "corrupt.ply" in rows["corrupt"]["reason"]
    assert rows["slow"]["status"] == "timed_out" and "5 s" in rows["slow"]["reason"]
    assert all("\n" not in (r["reason"] or "") for r in rows.values())
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(good)
    assert_consistent(out)
    assert summary.exit_code == 1 and summary.ran == 6 and summary.count("ok") == 3
    text = summary.format()
    assert "3 ok, 1 refused, 1 failed, 1 timed out" in text and "not a humanoid: RiggedSimple" in text
    # the layout `autorig eval` reads, with the same errors as the manifest's
    from autorig_warp.evaluate import evaluate_folder

    folder = evaluate_folder(out, tmp_path / "in")
    assert {n: round(e.core_mean, 4) for n, e in folder.bodies.items()} == {
        n: rows[n]["joint_error"]["core_mean_pct"] for n in good}

    # the same batch again: nothing to do (the failures stay failed without retry_failed)
    before = (out / "dev00_male_avg_T" / "rig.json").stat().st_mtime_ns
    again = fit_many([slow, tmp_path / "in"], out=out, jobs=2, timeout=5, progress=False, resolution=R)
    assert again.ran == 0 and again.skipped == 6 and again.exit_code == 1
    # retry the failures (not the fifo, which would time out again), with another body changed
    shutil.copy(data_path(BODIES[2] + ".ply"), tmp_path / "in" / f"{BODIES[0]}.ply")
    retry = fit_many([tmp_path / "in"], out=out, jobs=1, retry_failed=True, progress=False, resolution=R)
    ran = [r["name"] for r in read_manifest(out / MANIFEST)[-retry.ran:]]
    assert sorted(ran) == sorted(["corrupt", BODIES[0]])
    assert (out / "dev00_male_avg_T" / "rig.json").stat().st_mtime_ns != before
    assert_consistent(out)
    with pytest.raises(InputError, match="not a batch folder"):
        fit_many([tmp_path / "in"], out=tmp_path / "in", progress=False)


# ---------------------------------------------------------------------------
# a driver killed, or stopped with Ctrl-C, mid-batch

DRIVER = textwrap.dedent("""
    import sys
    from autorig_warp.batch import BatchInterrupted, fit_many

    if __name__ == "__main__":
        try:
            fit_many([sys.argv[1]], out=sys.argv[2], jobs=1, progress="lines", resolution=int(sys.argv[3]))
        except BatchInterrupted as stop:
            print(stop.summary.format())
            sys.exit(stop.summary.exit_code)
""")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["killed", "ctrl-c"])
def test_interrupted_driver_loses_nothing_finished(tmp_path, sig):
    names = bodies_folder(tmp_path / "in", copies=4)
    out = tmp_path / "out"
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "in"), str(out), str(R)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / MANIFEST).exists() and sum(r["status"] == "ok" for r in latest_rows(out).values()) >= 2:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the batch ended before it could be interrupted: " + proc.stderr.read().decode()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=30)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, stderr.decode()
        assert "not reached (interrupted)" in stdout.decode()
        assert_consistent(out)  # the driver itself cleaned up
    else:
        assert proc.returncode == -signal.SIGKILL
    finished = {n for n, r in latest_rows(out).items() if r["status"] == "ok"}
    assert 2 <= len(finished) < len(names)

    summary = fit_many([tmp_path / "in"], out=out, jobs=1, progress=False, resolution=R)
    rows = [r for r in read_manifest(out / MANIFEST) if "status" in r]
    assert summary.exit_code == 0 and summary.skipped == len(finished) and summary.ran == len(names) - len(finished)
    for name in finished:  # nothing finished was fitted again
        assert sum(r["name"] == name for r in rows) == 1
    assert {n for n, r in latest_rows(out).items() if r["status"] == "ok"} == set(names)
    assert_consistent(out)


def test_a_killed_worker_is_recorded_and_replaced(tmp_path):
    import multiprocessing
    import threading

    names = bodies_folder(tmp_path / "in")
    slow = tmp_path / "slow.ply"
    os.mkfifo(slow)  # keeps its worker busy until the worker is killed
    killed = []

    def kill_workers():
        for child in multiprocessing.active_children():
            os.kill(child.pid, signal.SIGKILL)
            killed.append(child.pid)

    def on_row(row, done, total):
        if done == 1:  # the only worker now has the fifo
            threading.Timer(1.0, kill_workers).start()

    inputs = [tmp_path / "in" / f"{names[0]}.ply", slow] + [tmp_path / "in" / f"{n}.ply" for n in names[1:]]
    summary = fit_many(inputs, out=tmp_path / "out", jobs=1, progress=on_row, resolution=R)
    assert killed
    assert summary.rows["slow"]["status"] == "failed" and "SIGKILL" in summary.rows["slow"]["reason"]
    assert all(summary.rows[n]["status"] == "ok" for n in names)  # the replacement did the rest
    assert summary.exit_code == 1 and len(summary.startup_s) == 2
    assert_consistent(tmp_path / "out")


def test_an_idle_worker_exits_at_once_and_keeps_what_it_printed():
    """_exit_now skips the interpreter's shutdown: what the worker printed must
    still reach its output, the exit status must be 0, the driver's end of
    the pipe must see the worker gone."""
    code = textwrap.dedent("""
        import multiprocessing as mp, sys
        from autorig_warp.batch.local import _exit_now
        parent, child = mp.Pipe()
        sys.stdout.write("printed, no newline")  # block-buffered: a pipe, not a terminal
        sys.stderr.write("and to stderr")
        try:
            _exit_now(child)
        finally:
            print("never reached")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "printed, no newline" and done.stderr == "and to stderr"


# ---------------------------------------------------------------------------
# the Dask path


def test_dask_local_cluster_writes_the_same_bytes(tmp_path):
    distributed = pytest.importorskip("distributed")
    from autorig_warp.batch import cluster as dask_cluster

    names = bodies_folder(tmp_path / "in")
    slow = tmp_path / "slow.ply"
    os.mkfifo(slow)
    local = fit_many([tmp_path / "in"], out=tmp_path / "local", jobs=2, progress=False, resolution=R)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  processes=True) as cluster, distributed.Client(cluster) as client:
        remote = fit_many([slow, tmp_path / "in"], out=tmp_path / "dask", client=client, timeout=4, progress=False,
                          resolution=R)
        assert len(client.nthreads()) == 2  # the worker stuck on the fifo was restarted
        # the nanny's MALLOC_TRIM_THRESHOLD_ undone in every worker, the restarted one too
        restored = client.run(lambda: dask_cluster._WARM.get("malloc_restored"))
        if platform.libc_ver()[0] == "glibc":
            assert list(restored.values()) == [True, True], restored
        # by address, as `autorig fit --scheduler` does: the same batch, all done already
        again = fit_many([slow, tmp_path / "in"], out=tmp_path / "dask", scheduler=cluster.scheduler_address,
                         timeout=4, progress=False, resolution=R)
        assert again.ran == 0 and again.skipped == 4 and again.runner == f"dask {cluster.scheduler_address}"
    assert local.count("ok") == remote.count("ok") == len(names)
    assert remote.rows["slow"]["status"] == "timed_out" and "restarted" in remote.rows["slow"]["reason"]
    assert len(remote.startup_s) == 2
    for name in names:
        a, b = (tmp_path / "local" / name), (tmp_path / "dask" / name)
        for f in ("rig.bvh", "character.glb"):
            assert (a / f).read_bytes() == (b / f).read_bytes(), (name, f)
        # rig.json, as `autorig fit` writes it, also records the stages' wall times: all else is the same bytes
        ja, jb = (json.loads((d / "rig.json").read_text()) for d in (a, b))
        assert ja.pop("timings_s").keys() == jb.pop("timings_s").keys()
        assert json.dumps(ja, indent=1) == json.dumps(jb, indent=1)
    workers = {r["worker"].split(" ")[0] for n, r in remote.rows.items() if n != "slow"}
    assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
    assert_consistent(tmp_path / "dask")


def test_restore_malloc_only_where_the_environment_fixed_a_threshold(monkeypatch):
    pytest.importorskip("distributed")
    from autorig_warp.batch.cluster import restore_malloc

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    assert restore_malloc() is False  # glibc's dynamic thresholds are on: nothing to undo
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")  # as a Dask nanny starts its worker
    assert restore_malloc() is (platform.libc_ver()[0] == "glibc")


def test_deadlines_skip_finished_and_restarted_tasks():
    pytest.importorskip("distributed")
    from autorig_warp.batch.cluster import _Deadlines

    clock, now = _Deadlines(10.0), time.monotonic()
    clock.started(now - 30, "a")  # past its limit
    clock.started(now - 30, "b")
    clock.started(now, "b")  # run again after a restart: the new start counts
    clock.started(now - 30, "c")
    clock.finished("c")
    assert clock.expired() == ["a"] and clock.expired() == []
    assert 0.01 <= clock.wait_s() <= 1.0
    assert _Deadlines(None).wait_s() == 1.0


# ---------------------------------------------------------------------------
# the command line


def test_command_line_runs_a_batch_for_a_folder_a_pattern_or_several_meshes(tmp_path, capsys):
    from autorig_warp.cli import main

    names = bodies_folder(tmp_path / "in")
    shutil.copy(NON_HUMANOID, tmp_path / "in" / "RiggedSimple.ply")
    argv = ["fit", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--resolution", str(R), "--jobs", "1",
            "--progress", "lines"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "3 ok, 1 refused, 0 failed, 0 timed out" in out and "[4/4]" in err, (out, err)
    assert main(argv) == 0
    assert "0 fitted, 4 done before and skipped" in capsys.readouterr().out
    pattern = str(tmp_path / "in" / "dev0[18]*.ply")
    assert main(["fit", str(tmp_path / "in" / f"{names[0]}.ply"), pattern, "--out", str(tmp_path / "two"),
                 "--resolution", str(R), "--jobs", "1", "--progress", "none"]) == 0
    assert sorted(p.name for p in (tmp_path / "two").iterdir() if p.is_dir()) == sorted(names)
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "in"), "--out", str(tmp_path / "three"), "--figures"]) == 2
    assert main(["fit", str(tmp_path / "none*.ply"), "--out", str(tmp_path / "four")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--figures is for one mesh" in err[0] and "no mesh files" in err[1], err
    assert not (tmp_path / "three").exists() and not (tmp_path / "four").exists()
