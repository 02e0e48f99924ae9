"""A fitted force law: load the shipped robot law and plot its energy landscape w(gamma, delta_bar)
at the robot's compression, with the stable states the robot switches between (found from the law
alone). Numpy only: no MuJoCo simulation.

    python examples/04_force_law.py           # a few seconds
"""

import matplotlib.pyplot as plt
import numpy as np

from crawler.robot.law import LatticeLaw
from crawler.robot.states import local_switching
from fe_surrogate.law.force_law import ForceLaw
from _common import output_folder

out, _ = output_folder("04_force_law", __doc__)
law = ForceLaw.load("robot")  # assets/force_law_robot.json; any force-law file path works too
eps = 0.06
lo, hi = law.domain.lo, law.domain.hi
gamma, delta_bar = np.meshgrid(np.linspace(lo[1], hi[1], 161), np.linspace(lo[2], hi[2], 141))
value = law.evaluate(np.full_like(gamma, eps), gamma, delta_bar)
print(f"domain eps {lo[0]:.3g}..{hi[0]:.3g}, gamma {lo[1]:.3g}..{hi[1]:.3g}, delta_bar {lo[2]:.3g}..{hi[2]:.3g}; "
      f"{np.mean(value.outside):.0%} of this slice outside the sampled domain")

# the states the robot switches between, from the law alone (crawler.robot.states)
cycle = local_switching(LatticeLaw.from_force_law(law, "robot"), eps)
states = {"symmetric": cycle.symmetric, "sheared": cycle.sheared}
for name, (g, d) in states.items():
    print(f"{name:9s} rest state: gamma = {g:+.4f}, delta_bar = {d:+.4f}")
print(f"switching forces f = dw/d delta_bar: forward {cycle.forward.force:+.4g}, back {cycle.back.force:+.4g}; "
      f"stride {cycle.stride_gamma:.4f} H per cycle")
w = np.where(value.outside, np.nan, value.w)

fig, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
levels = np.nanpercentile(w, np.linspace(0, 60, 25))
image = ax.contourf(gamma, delta_bar, w, levels=np.unique(levels), extend="max", cmap="viridis")
fig.colorbar(image, ax=ax, label="w = W / (mu L^2 depth)")
for name, (g, d) in states.items():
    ax.plot(g, d, "w*", ms=12)
    ax.annotate(name, (g, d), textcoords="offset points", xytext=(6, 6), color="w")
ax.set_xlabel("shear gamma = u_s / H")
ax.set_ylabel("hole opening delta_bar = delta / 2r")
ax.set_title(f"robot law at eps = {eps}")
fig.savefig(out / "landscape.png", dpi=120)
print(f"wrote {out / 'landscape.png'}")
