"""Blender's Automatic Weights (bone heat) for bench_skin.py, through bpy.

Blender runs in a subprocess (``python _skin_heat.py FOLDER COUNT``): bpy
keeps global state, and a crash in it must not take the benchmark down.

The bones Blender gets are, by default, those a rig of joint positions
implies (:func:`blender_tails`): the same information our ``bind`` gets, and
the bones issue 11's heat numbers were measured with (reproduced within a few
% on the anny bodies; /work/notes/skin_protocol.md). A rig file that stores
its own tails (the anny JSONs) may pass them instead (``heat-file`` in the
benchmark).

Meshes shorter than 1 unit are scaled to 2 first (heat fails silently below
about 1 unit); the weights are renormalised per vertex (Blender drops small
weights; its armature modifier divides by the summed weight as well), and
vertices Blender leaves in no group are counted and kept at rest, as its
armature modifier keeps them.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def blender_tails(rig) -> np.ndarray:
    """A tail per joint, Blender's bone for a rig of joint positions.

    The child that continues the parent's direction best (the spine's next
    joint, not a shoulder), else the end site, else half the parent bone
    further on; a zero-length bone gets a short +Y one (Blender deletes
    zero-length bones).

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    (j, 3) float64
    """
    pos = rig.positions
    tails = np.empty_like(pos)
    scale = float(np.ptp(pos, axis=0).max()) or 1.0
    for j in range(len(rig)):
        kids = rig.children(j)
        p = rig.parents[j]
        up = pos[j] - pos[p] if p >= 0 else np.array([0.0, 1.0, 0.0])
        if kids:
            d = [(pos[c] - pos[j]) @ up / (np.linalg.norm(pos[c] - pos[j]) * np.linalg.norm(up) + 1e-30) for c in kids]
            tails[j] = pos[kids[int(np.argmax(d))]]
        elif np.all(np.isfinite(rig.end_sites[j])):
            tails[j] = rig.end_sites[j]
        else:
            tails[j] = pos[j] + 0.5 * up if p >= 0 else pos[j] + 0.05 * scale * up
        if np.linalg.norm(tails[j] - pos[j]) < 1e-4 * scale:
            tails[j] = pos[j] + np.array([0.0, 1e-3 * scale, 0.0])
    return tails


def heat_weights(jobs: list) -> list:
    """Blender's Automatic Weights for each job.

    Parameters
    ----------
    jobs : list of (Mesh, Rig, (j,) bool deforming[, (j, 3) tails or None])
        Tails default to :func:`blender_tails`.

    Returns
    -------
    list of ((v, j) float64 weights renormalised, int unweighted vertices, float seconds in parent_set)
    """
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for k, (mesh, rig, deforming, *given) in enumerate(jobs):
            tails = given[0] if given and given[0] is not None else blender_tails(rig)
            height = mesh.height
            scale = 2.0 / height if height < 1.0 else 1.0
            np.savez(tmp / f"job{k}.npz", vertices=mesh.vertices * scale, faces=mesh.faces,
                     heads=rig.positions * scale, tails=tails * scale,
                     parents=rig.parents, deform=deforming, names=np.array(rig.names))
        proc = subprocess.run([sys.executable, __file__, str(tmp), str(len(jobs))], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"Blender worker failed: {proc.stderr.strip().splitlines()[-1:]}")
        out = []
        for k in range(len(jobs)):
            r = np.load(tmp / f"out{k}.npz")
            dense = r["weights"]
            total = dense.sum(axis=1, keepdims=True)
            out.append((np.divide(dense, total, out=np.zeros_like(dense), where=total > 0),
                        int((total[:, 0] <= 0).sum()), float(r["seconds"])))
        return out


def _armature(bpy, job):
    """The job's mesh object and armature object, in a fresh scene."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    me = bpy.data.meshes.new("body")
    me.from_pydata(job["vertices"].tolist(), [], job["faces"].tolist())
    me.update()
    obj = bpy.data.objects.new("body", me)
    bpy.context.scene.collection.objects.link(obj)
    arm_data = bpy.data.armatures.new("rig")
    arm = bpy.data.objects.new("rig", arm_data)
    bpy.context.scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for j, name in enumerate(job["names"]):
        eb = arm_data.edit_bones.new(str(name))
        eb.head, eb.tail = job["heads"][j].tolist(), job["tails"][j].tolist()
        eb.use_deform = bool(job["deform"][j])
        if job["parents"][j] >= 0:
            eb.parent = bones[job["parents"][j]]
        bones.append(eb)
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj, arm


def _worker(folder: Path, count: int) -> None:
    import bpy

    for k in range(count):
        job = np.load(folder / f"job{k}.npz")
        obj, arm = _armature(bpy, job)
        bpy.ops.object.select_all(action="DESELECT")
        obj.select_set(True)
        arm.select_set(True)
        bpy.context.view_layer.objects.active = arm
        t = time.perf_counter()
        bpy.ops.object.parent_set(type="ARMATURE_AUTO", keep_transform=True)
        seconds = time.perf_counter() - t
        names = [str(n) for n in job["names"]]
        col = {g.index: names.index(g.name) for g in obj.vertex_groups if g.name in names}
        weights = np.zeros((len(obj.data.vertices), len(names)), np.float64)
        for v in obj.data.vertices:
            for g in v.groups:
                if g.group in col:
                    weights[v.index, col[g.group]] = g.weight
        np.savez(folder / f"out{k}.npz", weights=weights, seconds=seconds)


if __name__ == "__main__":
    _worker(Path(sys.argv[1]), int(sys.argv[2]))
