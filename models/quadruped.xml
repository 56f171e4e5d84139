<mujoco model="quadsim_quadruped">
  <compiler angle="radian" meshdir="meshes"/>

  <option timestep="0.0005" cone="elliptic" iterations="50" ls_iterations="20"/>

  <size nkey="1"/>

  <default>
    <default class="quadruped">
      <geom friction="0.61" solref="0.00691873 0.74145" solimp="0.95"/>
      <default class="abduction">
        <joint range="-0.8 0.8" armature="0.0331846" axis="1 0 0" limited="true"/>
        <general ctrlrange="-1.75493 1.75493" ctrllimited="true" forcelimited="true" forcerange="-200 200" input="pos" biastype="affine" gainprm="2085.05" biasprm="0 -2085.05 -66.3692"/>
      </default>
      <default class="hip">
        <joint range="-2 2" armature="0.0330622" axis="0 1 0" limited="true"/>
        <general ctrlrange="-2.95493 2.95493" ctrllimited="true" forcelimited="true" forcerange="-200 200" input="pos" biastype="affine" gainprm="2077.36" biasprm="0 -2077.36 -66.1245"/>
      </default>
      <default class="knee">
        <joint range="-2.7 0.1" armature="0.00813973" axis="0 1 0" limited="true"/>
        <general ctrlrange="-3.65493 1.05493" ctrllimited="true" forcelimited="true" forcerange="-200 200" input="pos" biastype="affine" gainprm="511.435" biasprm="0 -511.435 -16.2795"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3"/>
        <default class="foot">
          <geom size="0.02 0 0"/>
          <site size="0.022 0 0" group="4"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="aluminium" rgba="0.72 0.74 0.78 1"/>
    <material name="dark" rgba="0.2 0.2 0.22 1"/>
    <mesh name="trunk" content_type="model/stl" file="trunk.stl"/>
    <mesh name="housing_left" content_type="model/stl" file="housing_left.stl"/>
    <mesh name="housing_right" content_type="model/stl" file="housing_right.stl"/>
    <mesh name="thigh" content_type="model/stl" file="thigh.stl"/>
    <mesh name="calf" content_type="model/stl" file="calf.stl"/>
    <mesh name="foot" content_type="model/stl" file="foot.stl"/>
  </asset>

  <worldbody>
    <body name="trunk" childclass="quadruped" pos="0 0 0.46">
      <inertial pos="0 0 0" quat="0 0.707107 0 0.707107" mass="14.52" diaginertia="0.336233 0.293629 0.0815772"/>
      <joint name="root" class="main" type="free"/>
      <geom name="trunk_visual" class="visual" quat="1 0 0 0" type="mesh" material="aluminium" mesh="trunk"/>
      <geom name="trunk_collision" class="collision" size="0.275 0.115 0.06" type="box"/>
      <site name="imu"/>
      <body name="FL_housing" pos="0.225 0.115 -0.04">
        <inertial pos="0 0.03 0" quat="0.707107 0 0 0.707107" mass="1" diaginertia="0.000794876 0.000697438 0.000697438"/>
        <joint name="FL_abduction" class="abduction"/>
        <geom name="FL_housing_visual" class="visual" quat="1 0 0 0" type="mesh" material="dark" mesh="housing_left"/>
        <body name="FL_thigh" pos="0 0.06 0">
          <inertial pos="0 0 -0.1" mass="1.2" diaginertia="0.00421581 0.00421581 0.000431618"/>
          <joint name="FL_hip" class="hip"/>
          <geom name="FL_thigh_visual" class="visual" type="mesh" material="aluminium" mesh="thigh"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.123077" mass="0.52" diaginertia="0.00231465 0.00231465 9.7385e-05"/>
            <joint name="FL_knee" class="knee"/>
            <geom name="FL_calf_visual" class="visual" type="mesh" material="aluminium" mesh="calf"/>
            <geom name="FL_foot_visual" class="visual" type="mesh" material="dark" mesh="foot"/>
            <geom name="FL_foot_collision" class="foot" pos="0 0 -0.2"/>
            <site name="FL_foot" class="foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="FR_housing" pos="0.225 -0.115 -0.04">
        <inertial pos="0 -0.03 0" quat="0.707107 0 0 0.707107" mass="1" diaginertia="0.000794876 0.000697438 0.000697438"/>
        <joint name="FR_abduction" class="abduction"/>
        <geom name="FR_housing_visual" class="visual" quat="1 0 0 0" type="mesh" material="dark" mesh="housing_right"/>
        <body name="FR_thigh" pos="0 -0.06 0">
          <inertial pos="0 0 -0.1" mass="1.2" diaginertia="0.00421581 0.00421581 0.000431618"/>
          <joint name="FR_hip" class="hip"/>
          <geom name="FR_thigh_visual" class="visual" type="mesh" material="aluminium" mesh="thigh"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.123077" mass="0.52" diaginertia="0.00231465 0.00231465 9.7385e-05"/>
            <joint name="FR_knee" class="knee"/>
            <geom name="FR_calf_visual" class="visual" type="mesh" material="aluminium" mesh="calf"/>
            <geom name="FR_foot_visual" class="visual" type="mesh" material="dark" mesh="foot"/>
            <geom name="FR_foot_collision" class="foot" pos="0 0 -0.2"/>
            <site name="FR_foot" class="foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RL_housing" pos="-0.225 0.115 -0.04">
        <inertial pos="0 0.03 0" quat="0.707107 0 0 0.707107" mass="1" diaginertia="0.000794876 0.000697438 0.000697438"/>
        <joint name="RL_abduction" class="abduction"/>
        <geom name="RL_housing_visual" class="visual" quat="1 0 0 0" type="mesh" material="dark" mesh="housing_left"/>
        <body name="RL_thigh" pos="0 0.06 0">
          <inertial pos="0 0 -0.1" mass="1.2" diaginertia="0.00421581 0.00421581 0.000431618"/>
          <joint name="RL_hip" class="hip"/>
          <geom name="RL_thigh_visual" class="visual" type="mesh" material="aluminium" mesh="thigh"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.123077" mass="0.52" diaginertia="0.00231465 0.00231465 9.7385e-05"/>
            <joint name="RL_knee" class="knee"/>
            <geom name="RL_calf_visual" class="visual" type="mesh" material="aluminium" mesh="calf"/>
            <geom name="RL_foot_visual" class="visual" type="mesh" material="dark" mesh="foot"/>
            <geom name="RL_foot_collision" class="foot" pos="0 0 -0.2"/>
            <site name="RL_foot" class="foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RR_housing" pos="-0.225 -0.115 -0.04">
        <inertial pos="0 -0.03 0" quat="0.707107 0 0 0.707107" mass="1" diaginertia="0.000794876 0.000697438 0.000697438"/>
        <joint name="RR_abduction" class="abduction"/>
        <geom name="RR_housing_visual" class="visual" quat="1 0 0 0" type="mesh" material="dark" mesh="housing_right"/>
        <body name="RR_thigh" pos="0 -0.06 0">
          <inertial pos="0 0 -0.1" mass="1.2" diaginertia="0.00421581 0.00421581 0.000431618"/>
          <joint name="RR_hip" class="hip"/>
          <geom name="RR_thigh_visual" class="visual" type="mesh" material="aluminium" mesh="thigh"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.123077" mass="0.52" diaginertia="0.00231465 0.00231465 9.7385e-05"/>
            <joint name="RR_knee" class="knee"/>
            <geom name="RR_calf_visual" class="visual" type="mesh" material="aluminium" mesh="calf"/>
            <geom name="RR_foot_visual" class="visual" type="mesh" material="dark" mesh="foot"/>
            <geom name="RR_foot_collision" class="foot" pos="0 0 -0.2"/>
            <site name="RR_foot" class="foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="FL_abduction" class="abduction" joint="FL_abduction"/>
    <general name="FL_hip" class="hip" joint="FL_hip"/>
    <general name="FL_knee" class="knee" joint="FL_knee"/>
    <general name="FR_abduction" class="abduction" joint="FR_abduction"/>
    <general name="FR_hip" class="hip" joint="FR_hip"/>
    <general name="FR_knee" class="knee" joint="FR_knee"/>
    <general name="RL_abduction" class="abduction" joint="RL_abduction"/>
    <general name="RL_hip" class="hip" joint="RL_hip"/>
    <general name="RL_knee" class="knee" joint="RL_knee"/>
    <general name="RR_abduction" class="abduction" joint="RR_abduction"/>
    <general name="RR_hip" class="hip" joint="RR_hip"/>
    <general name="RR_knee" class="knee" joint="RR_knee"/>
  </actuator>

  <sensor>
    <jointpos joint="FL_abduction" name="FL_abduction_pos"/>
    <jointpos joint="FL_hip" name="FL_hip_pos"/>
    <jointpos joint="FL_knee" name="FL_knee_pos"/>
    <jointpos joint="FR_abduction" name="FR_abduction_pos"/>
    <jointpos joint="FR_hip" name="FR_hip_pos"/>
    <jointpos joint="FR_knee" name="FR_knee_pos"/>
    <jointpos joint="RL_abduction" name="RL_abduction_pos"/>
    <jointpos joint="RL_hip" name="RL_hip_pos"/>
    <jointpos joint="RL_knee" name="RL_knee_pos"/>
    <jointpos joint="RR_abduction" name="RR_abduction_pos"/>
    <jointpos joint="RR_hip" name="RR_hip_pos"/>
    <jointpos joint="RR_knee" name="RR_knee_pos"/>
    <jointvel joint="FL_abduction" name="FL_abduction_vel"/>
    <jointvel joint="FL_hip" name="FL_hip_vel"/>
    <jointvel joint="FL_knee" name="FL_knee_vel"/>
    <jointvel joint="FR_abduction" name="FR_abduction_vel"/>
    <jointvel joint="FR_hip" name="FR_hip_vel"/>
    <jointvel joint="FR_knee" name="FR_knee_vel"/>
    <jointvel joint="RL_abduction" name="RL_abduction_vel"/>
    <jointvel joint="RL_hip" name="RL_hip_vel"/>
    <jointvel joint="RL_knee" name="RL_knee_vel"/>
    <jointvel joint="RR_abduction" name="RR_abduction_vel"/>
    <jointvel joint="RR_hip" name="RR_hip_vel"/>
    <jointvel joint="RR_knee" name="RR_knee_vel"/>
    <jointactuatorfrc joint="FL_abduction" name="FL_abduction_torque"/>
    <jointactuatorfrc joint="FL_hip" name="FL_hip_torque"/>
    <jointactuatorfrc joint="FL_knee" name="FL_knee_torque"/>
    <jointactuatorfrc joint="FR_abduction" name="FR_abduction_torque"/>
    <jointactuatorfrc joint="FR_hip" name="FR_hip_torque"/>
    <jointactuatorfrc joint="FR_knee" name="FR_knee_torque"/>
    <jointactuatorfrc joint="RL_abduction" name="RL_abduction_torque"/>
    <jointactuatorfrc joint="RL_hip" name="RL_hip_torque"/>
    <jointactuatorfrc joint="RL_knee" name="RL_knee_torque"/>
    <jointactuatorfrc joint="RR_abduction" name="RR_abduction_torque"/>
    <jointactuatorfrc joint="RR_hip" name="RR_hip_torque"/>
    <jointactuatorfrc joint="RR_knee" name="RR_knee_torque"/>
    <touch site="FL_foot" name="FL_foot_force"/>
    <touch site="FR_foot" name="FR_foot_force"/>
    <touch site="RL_foot" name="RL_foot_force"/>
    <touch site="RR_foot" name="RR_foot_force"/>
    <framepos objtype="xbody" objname="trunk" name="trunk_pos"/>
    <framequat objtype="xbody" objname="trunk" name="trunk_quat"/>
    <framelinvel objtype="xbody" objname="trunk" name="trunk_linvel"/>
    <frameangvel objtype="xbody" objname="trunk" name="trunk_angvel"/>
  </sensor>

  <custom>
    <numeric name="quadsim_rotor_inertia" size="12" data="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </custom>

  <keyframe>
    <key name="home"/>
  </keyframe>
</mujoco>
