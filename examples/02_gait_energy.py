"""The two gaits' energy per cycle at their default rates: local switching (a bellow in the central
hole pushes the lattice between its symmetric and sheared states) against global switching (a servo
compresses the whole lattice past its buckling point), each with the gait its force law derives.

The energy here is the positive actuator work per physics step (what a drive that cannot take energy
back pays), with the ringing after each snap and each gait's own stride. The like-for-like comparison
(equal stride, quasi-static, per-phase accounting, against FE in the same control mode) is the
report's headline: `crawler report --out out/report`.

    python examples/02_gait_energy.py         # ~1-2 min (two force-law kernels compile)
"""

import matplotlib.pyplot as plt

from crawler.gaits.for_law import global_gait_for, local_gait_for
from crawler.gaits.run import run_gait
from _common import output_folder

out, _ = output_folder("02_gait_energy", __doc__)
local = local_gait_for("robot")  # bellow forces matched to the robot law's switching forces
global_ = global_gait_for("baseline")  # the baseline lattice, eps 0.03 -> 0.0845 in 4 s ramps with 4 s holds
runs = {"local": run_gait(local, n_cycles=1, env={"law": "robot"}),
        "global": run_gait(global_, n_cycles=1, env={"law": "baseline"})}
summary = {name: run.summary() for name, run in runs.items()}
for name, s in summary.items():
    print(f"{name:6s}: stride {1e3 * s['stride_m']:.2f} mm per cycle of {s['period_s']:.1f} s, "
          f"energy {1e3 * s['energy_positive_J']:.1f} mJ per cycle (drive {1e3 * s['energy_positive_J_drive']:.1f} mJ), "
          f"cost of transport {s['cost_of_transport']:.3f}, switched every cycle: {s['switches_ok']}")
ratio = summary["local"]["energy_positive_J"] / summary["global"]["energy_positive_J"]
print(f"local / global positive work per cycle at the default rates and unequal strides: {ratio:.2f} "
      "(the report's headline compares them like for like)")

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
