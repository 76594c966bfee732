"""Sionna RT side of ``bench/lte_vs_sionna.py``; runs in ``.venv-sionna`` (no project imports).

Reads ``case.npz`` (tx [3], rx [N, 3], frequency; optional ``material``, an ITU name, default
concrete, and ``polarization``, default V) and ``mesh.ply`` (shared vertices) from the folder
given, traces with the same interactions as the project (LOS, specular up to depth 2,
first-order wedge diffraction, no refraction, no diffuse scattering, the material as a 1 m slab
— concrete attenuates ~57 dB/m at 2.1 GHz, so that is the project's half-space), isotropic
antennas, and writes ``sionna.npz``: per path rx index, delay, complex gain, labels and the
interaction points [2, 3] (NaN past the last interaction).
"""

import sys
import time
from pathlib import Path

import numpy as np
import sionna.rt as rt

INTER = {1: "R", 8: "D"}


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
              synthetic_array=True)
    solver(scene, **kw)  # JIT warm-up, not timed
    t0 = time.perf_counter()
    paths = solver(scene, **kw)
    seconds = time.perf_counter() - t0
    a_re, a_im = (np.array(x) for x in paths.a)
    gain = (a_re + 1j * a_im).reshape(len(case["rx"]), -1)
    tau = np.array(paths.tau).reshape(len(case["rx"]), -1)
    valid = np.array(paths.valid).reshape(len(case["rx"]), -1)
    inter = np.array(paths.interactions).reshape(2, len(case["rx"]), -1)
    verts = np.array(paths.vertices).reshape(2, len(case["rx"]), -1, 3)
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
    np.savez(d / "sionna.npz", rx=rx_i, delay_s=tau[rx_i, p_i], gain=gain[rx_i, p_i],
             points=points.transpose(1, 0, 2),
             label=np.array(labels), seconds=seconds, version=rt.__version__)


if __name__ == "__main__":
    main(sys.argv[1])
