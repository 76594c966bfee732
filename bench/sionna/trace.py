"""Sionna RT side of ``bench/lte_vs_sionna.py``; runs in ``.venv-sionna`` (no project imports).

Reads ``case.npz`` (tx [3], rx [N, 3], frequency; optional ``material``, an ITU name, default
concrete, ``polarization``, default V, ``seeds``, the sampler's seeds, one run each, default
42, and ``max_paths``, Sionna's ``max_num_paths_per_src``, default 10^6) and ``mesh.ply``
(shared vertices) from the folder given, traces with the same interactions as the project
(LOS, specular up to depth 2, first-order wedge diffraction, no refraction, no diffuse
scattering, the material as a 1 m slab — concrete attenuates ~57 dB/m at 2.1 GHz, so that is
the project's half-space), isotropic antennas, and writes ``sionna.npz``: per path, each once
over the seeds' runs, rx index, delay, complex gain, label, the interaction points [2, 3]
(NaN past the last interaction) and the first run that found it.
"""

import sys
import time
from pathlib import Path

import numpy as np
import sionna.rt as rt

INTER = {1: "R", 8: "D"}
C_M_S = 299_792_458.0


def main(folder: str) -> None:
    d = Path(folder)
    case = np.load(d / "case.npz")
    scene = rt.load_scene()
    scene.frequency = float(case["frequency_hz"])
    kind = str(case["material"]) if "material" in case else "concrete"
    material = rt.ITURadioMaterial(kind, kind, thickness=1.0)
    scene.edit(add=rt.SceneObject(fname=str(d / "mesh.ply"), name="city", radio_material=material))
    polarization = str(case["polarization"]) if "polarization" in case else "V"
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso",
                                    polarization=polarization)
    scene.rx_array = scene.tx_array
    scene.add(rt.Transmitter("tx", position=case["tx"].tolist()))
    for i, r in enumerate(case["rx"]):
        scene.add(rt.Receiver(f"rx{i}", position=r.tolist()))
    solver = rt.PathSolver()
    kw = dict(max_depth=2, los=True, specular_reflection=True, diffuse_reflection=False,
              refraction=False, diffraction=True, edge_diffraction=False,
              diffraction_lit_region=True, samples_per_src=int(case["samples"]),
              synthetic_array=True,
              max_num_paths_per_src=int(case["max_paths"]) if "max_paths" in case else 10**6)
    solver(scene, **kw)  # JIT warm-up, not timed
    runs, seconds = [], []
    for seed in case["seeds"] if "seeds" in case else [42]:
        t0 = time.perf_counter()
        paths = solver(scene, **kw, seed=int(seed))
        seconds.append(time.perf_counter() - t0)
        runs.append(_valid_paths(paths, len(case["rx"])))
    run = np.concatenate([np.full(len(r[0]), i) for i, r in enumerate(runs)])
    rx, delay, gain, points, label = (np.concatenate(x) for x in zip(*runs, strict=True))
    np.savez(d / "sionna.npz", **_union(rx, delay, gain, points, label, run),
             seconds=seconds[0], seconds_per_seed=seconds, version=rt.__version__)


def _valid_paths(paths, n_rx: int) -> tuple:
    """One solver call's valid paths: rx index, delay, complex gain, interaction points, label."""
    a_re, a_im = (np.array(x) for x in paths.a)
    gain = (a_re + 1j * a_im).reshape(n_rx, -1)
    tau = np.array(paths.tau).reshape(n_rx, -1)
    valid = np.array(paths.valid).reshape(n_rx, -1)
    inter = np.array(paths.interactions).reshape(2, n_rx, -1)
    verts = np.array(paths.vertices).reshape(2, n_rx, -1, 3)
    rx_i, p_i = np.nonzero(valid)
    labels = []
    for r, p in zip(rx_i, p_i, strict=True):
        lab = ""
        for depth in range(2):
            t = int(inter[depth, r, p])
            if t == 0:
                break
            letter = INTER.get(t, "?")
            if letter == "R":
                letter = "G" if abs(verts[depth, r, p, 2]) < 1e-3 else "W"
            lab += letter
        labels.append(lab or "L")
    points = np.where((inter[:, rx_i, p_i] > 0)[..., None], verts[:, rx_i, p_i], np.nan)
    return rx_i, tau[rx_i, p_i], gain[rx_i, p_i], points.transpose(1, 0, 2), np.array(labels)


def _union(rx, delay, gain, points, label, run, same_s: float = 1e-3 / C_M_S) -> dict:
    """The paths of several seeded runs, each once: a path is the same path when its receiver
    and label agree and its delay is within 1 mm of the one before it (sorted by delay);
    ``first_run`` is the first run that found it."""
    order = np.lexsort((delay, label, rx))
    rx, delay, gain, points, label, run = (x[order] for x in (rx, delay, gain, points, label,
                                                              run))
    new = np.ones(len(rx), bool)
    new[1:] = (rx[1:] != rx[:-1]) | (label[1:] != label[:-1]) \
        | (delay[1:] - delay[:-1] > same_s)
    starts = np.flatnonzero(new)
    return {"rx": rx[new], "delay_s": delay[new], "gain": gain[new], "points": points[new],
            "label": label[new], "first_run": np.minimum.reduceat(run, starts)
            if len(run) else run}


if __name__ == "__main__":
    main(sys.argv[1])
