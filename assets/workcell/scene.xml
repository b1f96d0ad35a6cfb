<!-- Viewing wrapper for the work cell alone. -->
<mujoco model="workcell_scene">
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <include file="workcell.xml"/>
</mujoco>
