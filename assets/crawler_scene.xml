<mujoco model="crawler_scene">
  <!--
    Crawler scene: the robot on a flat worktop. Only the pad-worktop contact
    pairs exist (every geom has contype = conaffinity = 0). crawler.robot.mjcf sets
    the options, the pairs' friction and softness, nuserdata (the in-step energy
    ledger) and the "home" keyframe from crawler.robot.params. Units: m, kg, s, N.

    Friction: elliptic cones (the exact isotropic Coulomb limit |f_t| <= mu f_n)
    and impratio (friction-to-normal impedance ratio, SceneParams
    .friction_impedance_ratio) >> 1. MuJoCo's friction is regularized: a pressed
    pad under a tangential load below mu f_n creeps at a speed proportional to
    the friction constraint's softness, which impratio divides; at 1000 the
    creep is below 1e-3 mm/s up to 90% of the static capacity (the noslip
    solver does not help here: measured, it holds only below half the capacity
    with pyramidal cones and not at all with elliptic ones).
  -->
  <include file="crawler_robot.xml"/>

  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81" cone="elliptic" impratio="1000"/>
  <size nuserdata="1"/>

  <default>
    <default class="worktop">
      <geom type="plane" contype="0" conaffinity="0" group="0" rgba="0.8 0.8 0.75 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="worktop" class="worktop" size="1 1 0.01"/>
  </worldbody>

  <contact>
    <pair name="pad_bottom" geom1="pad_bottom" geom2="worktop" condim="3"
          friction="0.8 0.8 0.005 0.0001 0.0001" solref="0.002 1" solimp="0.99 0.99 0.001 0.5 2"/>
    <pair name="pad_top" geom1="pad_top" geom2="worktop" condim="3"
          friction="0.8 0.8 0.005 0.0001 0.0001" solref="0.002 1" solimp="0.99 0.99 0.001 0.5 2"/>
  </contact>
</mujoco>
