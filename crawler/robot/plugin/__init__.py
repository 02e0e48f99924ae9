"""The lattice as a MuJoCo engine plugin ("crawler.lattice", a passive-force plugin in C).

`build` compiles `lattice_plugin.c` at first use and loads it (standard library only: it is
also the `mujoco.plugins` entry point); `model` writes a scene's MJCF with the law carried in
a custom numeric, so any MuJoCo host applies the lattice. See docs/plugin.md.
"""
