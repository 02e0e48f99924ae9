<mujoco model="crawler_robot">
  <!--
    Crawler robot (docs/physics.md): the buckling lattice lies flat on the worktop
    (x: shear direction along the glides, y: lattice height, z: up, the lattice
    depth). Its bottom and top edges are bonded into two rigid fixtures, each on a
    carriage gliding along x; under each carriage a pneumatic bellow presses a
    friction pad onto the worktop. "delta" is the opening of the lattice's
    central hole, driven by the central bellow. The lattice itself has no
    geometry here: its forces are the gradient of the reduced force law,
    applied by crawler.robot.callback on glide_top - glide_bottom (shear), delta and,
    in the global gait, compress.

    Base model: crawler.robot.mjcf sets every size, mass, gain and force from
    crawler.robot.params and strips what a gait does not need (the compression slide
    for the local gait, the central bellow for the global one). The numbers
    below are the defaults at lattice scale 2.5. Units: m, kg, s, N.
  -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="crawler">
      <default class="glide">
        <joint type="slide" axis="1 0 0" damping="0.5"/>
      </default>
      <default class="pad">
        <joint type="slide" axis="0 0 1"/>
        <!-- The bellow as a spring-damper towards its free extension
             stroke (1 - 2 p), p the filtered inflation command in [0, 1]:
             force (N, +z) = -2 k stroke p + k stroke - k z - c dz/dt,
             clipped to [-press, lift]. -->
        <general dyntype="filter" dynprm="0.05" gaintype="fixed" gainprm="-30" biastype="affine"
                 biasprm="15 -5000 -10" ctrlrange="0 1" forcerange="-10 2"/>
      </default>
      <default class="bellow">
        <joint type="slide" axis="0 1 0"/>
        <!-- force (N, + opens the hole) filters the force demand (N). -->
        <general dyntype="filter" dynprm="0.05" gainprm="1" ctrlrange="-10 10" forcerange="-10 10"/>
      </default>
      <default class="compression">
        <!-- + compresses the lattice: eps = eps0 + q / H. The servo's damping is the
             joint's (implicit in the Euler integrator), its actuator a pure
             stiffness on the filtered target p: force (N) = kp (p - q),
             dp/dt = (ctrl - p) / timeconst. -->
        <joint type="slide" axis="0 -1 0" damping="190"/>
        <position kp="1e6" kv="0" timeconst="0.1"/>
      </default>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom type="box" contype="0" conaffinity="0" group="3" density="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="bottom" childclass="crawler" pos="0 -0.01 0.058">
      <joint name="glide_bottom" class="glide"/>
      <inertial pos="0 0 0" mass="0.78" diaginertia="0.0017 0.0011 0.0011"/>
      <geom name="fixture_bottom" class="visual" size="0.06275 0.01 0.05" rgba="0.55 0.55 0.6 1"/>
      <body name="pad_bottom" pos="0 0 -0.0555">
        <joint name="pad_bottom" class="pad"/>
        <inertial pos="0 0 0" mass="0.02" diaginertia="2.4e-05 2.4e-05 7e-07"/>
        <geom name="pad_bottom" class="collision" size="0.06 0.01 0.0025"/>
        <geom name="pad_bottom_visual" class="visual" size="0.06 0.01 0.0025" rgba="0.15 0.15 0.15 1"/>
      </body>
    </body>
    <body name="carriage_top" childclass="crawler" pos="0 0.12797 0.058">
      <joint name="glide_top" class="glide"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="0.00015 0.00011 0.00011"/>
      <!-- The compression servo sits on the top carriage and moves the top fixture
           along y (global gait; the local gait welds the fixture to the carriage).
           The pad hangs from the carriage, so compressing never slides a pressed pad. -->
      <body name="top" pos="0 0 0">
        <joint name="compress" class="compression"/>
        <inertial pos="0 0 0" mass="0.88" diaginertia="0.0019 0.0012 0.0012"/>
        <geom name="fixture_top" class="visual" size="0.06275 0.01 0.05" rgba="0.55 0.55 0.6 1"/>
      </body>
      <body name="pad_top" pos="0 0 -0.0555">
        <joint name="pad_top" class="pad"/>
        <inertial pos="0 0 0" mass="0.02" diaginertia="2.4e-05 2.4e-05 7e-07"/>
        <geom name="pad_top" class="collision" size="0.06 0.01 0.0025"/>
        <geom name="pad_top_visual" class="visual" size="0.06 0.01 0.0025" rgba="0.15 0.15 0.15 1"/>
      </body>
    </body>
    <body name="hole" childclass="crawler" pos="0 0.05898 0.058">
      <joint name="delta" class="bellow"/>
      <inertial pos="0 0 0" mass="0.019" diaginertia="1e-06 1e-06 1e-06"/>
    </body>
  </worldbody>

  <actuator>
    <general name="pad_bottom" class="pad" joint="pad_bottom"/>
    <general name="pad_top" class="pad" joint="pad_top"/>
    <general name="bellow" class="bellow" joint="delta"/>
    <position name="compress" class="compression" joint="compress" ctrlrange="-0.007 0.0075"/>
  </actuator>
</mujoco>
