"""Regenerate the figures of docs/: the LTE multipath error envelope.

Run:  python docs/make_figures.py   (docs/report_screenshot.png is a headless-Chromium capture
of reports/helsinki/report.html, as the report test takes it.)
"""

from pathlib import Path

import matplotlib
import numpy as np

from stages.lte import multipath_error_envelope

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

taus = np.linspace(0.0, 2.5, 251)
fig, ax = plt.subplots(figsize=(6, 3.5))
for alpha, label in ((0.5, "in-phase echo (α = +0.5)"), (-0.5, "anti-phase echo (α = −0.5)")):
    ax.plot(taus, multipath_error_envelope(taus, alpha), label=label)
ax.axhline(0, color="k", lw=0.5)
ax.set_xlabel("echo delay τ / T_s")
ax.set_ylabel("range bias −c·T_s·e* (m)")
ax.set_title("LTE early-minus-late power discriminator: multipath error envelope\n"
             "B = 200 subcarriers, ξ = 0.5, T_s = 1/(15 kHz·2048)", fontsize=9)
ax.legend(fontsize=8)
fig.tight_layout()
out = Path(__file__).with_name("lte_multipath_envelope.png")
fig.savefig(out, dpi=110)
print(out)
