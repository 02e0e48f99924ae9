"""The two gaits' energy per cycle: local switching (a bellow in the central hole pushes the
lattice between its symmetric and sheared states) against global switching (a servo compresses the
whole lattice past its buckling point), as the report runs them.

    python examples/02_gait_energy.py         # ~1-2 min (two force-law kernels compile)
"""

import matplotlib.pyplot as plt

from crawler.gaits.definitions import GlobalGait
from crawler.gaits.run import local_gait_for, run_gait
from _common import output_folder

out, _ = output_folder("02_gait_energy", __doc__)
local = local_gait_for("robot")  # bellow forces matched to the robot law's switching forces
# the report's global gait: the baseline lattice, eps 0.03 -> 0.0845 in 4 s ramps with 4 s holds
global_ = GlobalGait(compression_low=0.03, compression_high=0.0845, ramp_up=4.0, ramp_down=4.0, hold=4.0)
runs = {"local": run_gait(local, n_cycles=1, env={"law": "robot"}),
        "global": run_gait(global_, n_cycles=1, env={"law": "baseline"})}
summary = {name: run.summary() for name, run in runs.items()}
for name, s in summary.items():
    print(f"{name:6s}: stride {1e3 * s['stride_m']:.2f} mm per cycle of {s['period_s']:.1f} s, "
          f"energy {1e3 * s['energy_positive_J']:.1f} mJ per cycle (drive {1e3 * s['energy_positive_J_drive']:.1f} mJ), "
          f"cost of transport {s['cost_of_transport']:.3f}, switched every cycle: {s['switches_ok']}")
ratio = summary["local"]["energy_positive_J"] / summary["global"]["energy_positive_J"]
print(f"local / global energy per cycle: {ratio:.2f}")

fig, ax = plt.subplots(figsize=(5, 3.2), layout="constrained")
names = list(summary)
parts = ("drive", "pad_top", "pad_bottom")
bottom = [0.0, 0.0]
for part in parts:
    values = [1e3 * summary[n][f"energy_positive_J_{part}"] for n in names]
    ax.bar(names, values, bottom=bottom, label=part)
    bottom = [b + v for b, v in zip(bottom, values)]
ax.set_ylabel("positive work per cycle (mJ)")
ax.set_title(f"local / global = {ratio:.2f}")
ax.legend(frameon=False)
fig.savefig(out / "energy_per_cycle.png", dpi=120)
print(f"wrote {out / 'energy_per_cycle.png'}")
