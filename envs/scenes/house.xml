<mujoco model="house_id_0">
  <compiler angle="radian"/>

  <option timestep="0.005" integrator="implicitfast" iterations="50" ls_iterations="20"/>

  <size memory="2M" nkey="1"/>

  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.3 0.3 0.3"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" friction="0.8 0.02 0.01" rgba="0.25 0.25 0.28 1"/>
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" rgba="0.8 0.3 0.3 0.4"/>
    </default>
    <default class="foot">
      <geom size="0.04 0 0" contype="1" conaffinity="1" priority="1" friction="1" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="leg">
      <joint armature="0.01"/>
      <general input="pos" biastype="affine" gainprm="300" biasprm="0 -300 -6"/>
      <default class="hip">
        <joint range="-0.75 0.75" axis="1 0 0"/>
        <general ctrlrange="-0.75 0.75" forcerange="-91.0035 91.0035"/>
      </default>
      <default class="thigh">
        <joint range="-1 3.5" axis="0 1 0"/>
        <general ctrlrange="-1 3.5" forcerange="-93.33 93.33"/>
      </default>
      <default class="calf">
        <joint range="-2.6 -0.6" axis="0 1 0"/>
        <general ctrlrange="-2.6 -0.6" forcerange="-140 140"/>
      </default>
    </default>
    <default class="arm">
      <joint armature="0.005" damping="1"/>
      <general forcerange="-30 30" input="pos" biastype="affine" gainprm="400" biasprm="0 -400 -40"/>
    </default>
    <default class="finger">
      <joint type="slide" range="0 0.04" armature="0.01" damping="2" axis="0 1 0"/>
      <geom size="0.03 0.008 0.012" type="box" contype="1" conaffinity="1" condim="4" friction="1.5 0.05" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="second_main">
      <geom contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>

  <asset>
    <texture type="2d" colorspace="auto" name="floor_tex" builtin="checker" rgb1="0.507694 0.557694 0.607694" rgb2="0.457694 0.507694 0.557694" width="64" height="64"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="12 12"/>
  </asset>

  <worldbody>
    <geom name="floor" size="6 4 0.05" pos="4.5 2.5 0" type="plane" contype="1" conaffinity="1" rgba="0.45 0.5 0.55 1" material="floor_mat"/>
    <geom name="wall_south0" size="5.105 0.05 1" pos="4.005 -1.05 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_north0" size="5.105 0.05 1" pos="4.005 6.05 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_west0" size="0.05 3.6 1" pos="-1.05 2.5 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_hall0" size="1 0.05 1" pos="0 1.05 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_hall1" size="1.65 0.05 1" pos="3.85 1.05 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_hall2" size="1.155 0.05 1" pos="7.855 1.05 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_partition0" size="0.05 2.45 1" pos="4 3.55 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_east0" size="0.05 0.573628 1" pos="9.06 -0.526372 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_east1" size="0.05 2.65486 1" pos="9.06 3.44514 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="wall_east_header" size="0.05 0.371511 0.125" pos="9.06 0.418767 1.875" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="closet_south0" size="0.475 0.05 1" pos="9.585 -0.102745 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="closet_north0" size="0.475 0.05 1" pos="9.585 0.940278 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="closet_east0" size="0.05 0.571511 1" pos="10.01 0.418767 1" type="box" contype="1" conaffinity="1" rgba="0.851266 0.834276 0.846049 1"/>
    <geom name="bin_bottom" size="0.138 0.138 0.008" pos="2.78485 2.46819 0.008" type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.3 1"/>
    <geom name="bin_wall_px" size="0.008 0.138 0.09" pos="2.92285 2.46819 0.09" type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.3 1"/>
    <geom name="bin_wall_nx" size="0.008 0.138 0.09" pos="2.64685 2.46819 0.09" type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.3 1"/>
    <geom name="bin_wall_py" size="0.138 0.008 0.09" pos="2.78485 2.60619 0.09" type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.3 1"/>
    <geom name="bin_wall_ny" size="0.138 0.008 0.09" pos="2.78485 2.33019 0.09" type="box" contype="1" conaffinity="1" rgba="0.25 0.25 0.3 1"/>
    <light name="sun" castshadow="false" pos="0 0 4" dir="-0.0359955 0.0744608 -0.996574" type="directional"/>
    <body name="trunk" childclass="leg" pos="0 0 0.516">
      <inertial pos="0.008987 0.002243 0.003013" quat="0.00241752 0.690498 0.00395452 0.723319" mass="25" diaginertia="0.785078 0.756329 0.181841"/>
      <joint name="root" type="free" armature="0"/>
      <geom name="trunk_collision" class="collision" size="0.3235 0.15 0.075" type="box"/>
      <geom name="trunk_visual" size="0.3235 0.15 0.075" type="box" rgba="0.85 0.85 0.85 1"/>
      <site name="imu" size="0.01"/>
      <site name="head_cam_site" size="0.01" pos="0.36 0 0.11"/>
      <camera name="head_cam" quat="0.62721 0.326508 -0.326508 -0.62721" pos="0.36 0 0.11" fovy="59"/>
      <body name="FR_hip" pos="0.3455 -0.072 0">
        <inertial pos="-0.020298 -0.009758 0.000109" quat="0.515711 0.514255 0.484236 0.48487" mass="2.1" diaginertia="0.00879282 0.00606036 0.00404851"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom size="0.05 0.04" quat="0.707107 0 0.707107 0" type="cylinder"/>
        <body name="FR_thigh" pos="0 -0.12675 0">
          <inertial pos="-0.000235 0.028704 -0.054169" quat="0.740241 -0.0365363 0.0756343 0.667074" mass="3.934" diaginertia="0.0469979 0.0445835 0.00759726"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh_collision" class="collision" size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <geom size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <body name="FR_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" quat="0.707228 -0.00602575 -0.00605025 0.706934" mass="0.857" diaginertia="0.0151595 0.0150153 0.000371478"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf_collision" class="collision" size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <geom size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <site name="FR_knee" size="0.01"/>
            <body name="FR_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-05 3.2e-05 3.2e-05"/>
              <geom name="FR_foot" class="foot"/>
              <site name="FR_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.3455 0.072 0">
        <inertial pos="-0.020298 0.009758 0.000109" quat="0.48487 0.484236 0.514255 0.515711" mass="2.1" diaginertia="0.00879282 0.00606036 0.00404851"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom size="0.05 0.04" quat="0.707107 0 0.707107 0" type="cylinder"/>
        <body name="FL_thigh" pos="0 0.12675 0">
          <inertial pos="-0.000235 -0.028704 -0.054169" quat="0.667074 0.0756343 -0.0365363 0.740241" mass="3.934" diaginertia="0.0469979 0.0445835 0.00759726"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh_collision" class="collision" size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <geom size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <body name="FL_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" quat="0.707228 -0.00602575 -0.00605025 0.706934" mass="0.857" diaginertia="0.0151595 0.0150153 0.000371478"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf_collision" class="collision" size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <geom size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <site name="FL_knee" size="0.01"/>
            <body name="FL_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-05 3.2e-05 3.2e-05"/>
              <geom name="FL_foot" class="foot"/>
              <site name="FL_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.3455 -0.072 0">
        <inertial pos="0.020298 -0.009758 0.000109" quat="0.484236 0.48487 0.515711 0.514255" mass="2.1" diaginertia="0.00879282 0.00606036 0.00404851"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom size="0.05 0.04" quat="0.707107 0 0.707107 0" type="cylinder"/>
        <body name="RR_thigh" pos="0 -0.12675 0">
          <inertial pos="-0.000235 0.028704 -0.054169" quat="0.740241 -0.0365363 0.0756343 0.667074" mass="3.934" diaginertia="0.0469979 0.0445835 0.00759726"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh_collision" class="collision" size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <geom size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <body name="RR_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" quat="0.707228 -0.00602575 -0.00605025 0.706934" mass="0.857" diaginertia="0.0151595 0.0150153 0.000371478"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf_collision" class="collision" size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <geom size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <site name="RR_knee" size="0.01"/>
            <body name="RR_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-05 3.2e-05 3.2e-05"/>
              <geom name="RR_foot" class="foot"/>
              <site name="RR_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.3455 0.072 0">
        <inertial pos="0.020298 0.009758 0.000109" quat="0.514255 0.515711 0.48487 0.484236" mass="2.1" diaginertia="0.00879282 0.00606036 0.00404851"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom size="0.05 0.04" quat="0.707107 0 0.707107 0" type="cylinder"/>
        <body name="RL_thigh" pos="0 0.12675 0">
          <inertial pos="-0.000235 -0.028704 -0.054169" quat="0.667074 0.0756343 -0.0365363 0.740241" mass="3.934" diaginertia="0.0469979 0.0445835 0.00759726"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh_collision" class="collision" size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <geom size="0.175 0.025 0.04" pos="0 0 -0.175" quat="0.707105 0 0.707108 0" type="box"/>
          <body name="RL_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" quat="0.707228 -0.00602575 -0.00605025 0.706934" mass="0.857" diaginertia="0.0151595 0.0150153 0.000371478"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf_collision" class="collision" size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <geom size="0.02 0.145" pos="0 0 -0.165" type="capsule"/>
            <site name="RL_knee" size="0.01"/>
            <body name="RL_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-05 3.2e-05 3.2e-05"/>
              <geom name="RL_foot" class="foot"/>
              <site name="RL_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="link00" childclass="arm" pos="0.3 0 0.09">
        <inertial pos="-0.00334984 -0.00013615 0.0249584" quat="-0.00692206 0.682592 0.00133282 0.730766" mass="0.472475" diaginertia="0.000531375 0.000415207 0.000378658"/>
        <geom size="0.045 0.03" pos="0 0 0.03" type="cylinder" rgba="0.2 0.2 0.2 1"/>
        <site name="arm_base" size="0.01"/>
        <body name="link01" pos="0 0 0.0585">
          <inertial pos="2.47e-06 -0.00025198 0.0231717" quat="0.708578 0.705633 0.000281462 -0.000355928" mass="0.673326" diaginertia="0.00128328 0.000839362 0.000719308"/>
          <joint name="z1_waist" range="-2.618 2.618"/>
          <geom size="0.04 0.025" pos="0 0 0.02" type="cylinder" rgba="0.2 0.2 0.2 1"/>
          <body name="link02" pos="0 0 0.045">
            <inertial pos="-0.110126 0.00240029 0.00158266" quat="0.00748059 0.707092 -0.0114473 0.70699" mass="1.19132" diaginertia="0.0246612 0.0243113 0.00100468"/>
            <joint name="z1_shoulder" range="0 2.9671" damping="2" axis="0 1 0"/>
            <geom name="link02_collision" class="collision" size="0.03 0.155" pos="-0.175 0 0" quat="0.707107 0 0.707107 0" type="capsule"/>
            <geom size="0.03 0.155" pos="-0.175 0 0" quat="0.707107 0 0.707107 0" type="capsule" rgba="0.85 0.85 0.85 1"/>
            <body name="link03" pos="-0.35 0 0">
              <inertial pos="0.106092 -0.00541815 0.0347638" quat="0.540557 0.443576 0.426318 0.573839" mass="0.839409" diaginertia="0.00954365 0.00938711 0.000558432"/>
              <joint name="z1_elbow" range="-2.8798 0" axis="0 1 0"/>
              <geom name="link03_collision" class="collision" size="0.025 0.0927699" pos="0.11 0 0.0325" quat="0.615412 0 -0.788205 0" type="capsule"/>
              <geom size="0.025 0.0927699" pos="0.11 0 0.0325" quat="0.615412 0 -0.788205 0" type="capsule" rgba="0.85 0.85 0.85 1"/>
              <site name="elbow_probe" size="0.03"/>
              <site name="forearm_probe" size="0.03" pos="0.11 0 0.03"/>
              <body name="link04" pos="0.218 0 0.057">
                <inertial pos="0.0436668 0.00364738 -0.00170192" quat="0.0390835 0.726445 -0.0526787 0.684087" mass="0.564046" diaginertia="0.000981656 0.00094053 0.000302655"/>
                <joint name="z1_wrist_angle" range="-1.5184 1.5184" axis="0 1 0"/>
                <geom size="0.025 0.03" pos="0.03 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.2 0.2 0.2 1"/>
                <body name="link05" pos="0.07 0 0">
                  <inertial pos="0.0312153 0 0.00646316" quat="0.462205 0.535209 0.537851 0.45895" mass="0.389385" diaginertia="0.000558961 0.000547317 0.000167332"/>
                  <joint name="z1_forearm_roll" range="-1.3439 1.3439"/>
                  <geom size="0.024 0.0225" pos="0.0225 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.2 0.2 0.2 1"/>
                  <body name="link06" pos="0.0492 0 0">
                    <inertial pos="0.0241569 -0.00017355 -0.00143876" quat="0.998779 0.0457735 -0.00663717 0.0173548" mass="0.288758" diaginertia="0.00018333 0.000147464 0.000146786"/>
                    <joint name="z1_wrist_rotate" range="-2.7925 2.7925" axis="1 0 0"/>
                    <geom size="0.03 0.02" pos="0.02 0 0" quat="0.707107 0 0.707107 0" type="cylinder" rgba="0.2 0.2 0.2 1"/>
                    <camera name="wrist_cam" quat="0.579224 0.405586 -0.405586 -0.579224" pos="0.04 0 0.055" fovy="58"/>
                    <body name="gripper" pos="0.051 0 0">
                      <inertial pos="0.0476443 -0.00035819 -0.00249162" mass="0.526037" diaginertia="0.00038683 0.00068614 0.00066293"/>
                      <geom name="gripper_palm_collision" class="collision" size="0.03 0.05 0.02" pos="0.03 0 0" type="box"/>
                      <geom size="0.03 0.05 0.02" pos="0.03 0 0" type="box" rgba="0.3 0.3 0.3 1"/>
                      <site name="gripper_probe" size="0.04" pos="0.03 0 0"/>
                      <site name="ee" size="0.012" pos="0.1 0 0" rgba="1 0 0 1"/>
                      <body name="finger_left" pos="0.1 0 0">
                        <inertial pos="0 0.008 0" mass="0.138107" diaginertia="5e-05 5e-05 5e-05"/>
                        <joint name="finger_left" class="finger"/>
                        <geom name="finger_left" class="finger" pos="0 0.008 0"/>
                      </body>
                      <body name="finger_right" pos="0.1 0 0">
                        <inertial pos="0 -0.008 0" mass="0.138107" diaginertia="5e-05 5e-05 5e-05"/>
                        <joint name="finger_right" class="finger" axis="0 -1 0"/>
                        <geom name="finger_right" class="finger" pos="0 -0.008 0"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="door" pos="8.98 0.720278 0">
      <joint name="door_hinge" range="0 1.6" damping="1" frictionloss="0.2"/>
      <geom name="door_panel" size="0.02 0.296511 0.79" pos="0.02 -0.301511 0.81" type="box" contype="1" conaffinity="1" rgba="0.6 0.45 0.3 1" mass="8"/>
      <geom name="door_handle" size="0.012 0.012 0.08" pos="-0.05 -0.48944 0.866031" type="box" contype="1" conaffinity="1" rgba="0.75 0.75 0.78 1"/>
      <geom name="door_handle_post0" size="0.02 0.008 0.008" pos="-0.025 -0.48944 0.806031" type="box" contype="1" conaffinity="1" rgba="0.75 0.75 0.78 1"/>
      <geom name="door_handle_post1" size="0.02 0.008 0.008" pos="-0.025 -0.48944 0.926031" type="box" contype="1" conaffinity="1" rgba="0.75 0.75 0.78 1"/>
    </body>
    <body name="button" pos="8.87 -0.371787 0.838859">
      <joint name="button_press" type="slide" stiffness="250" range="0 0.015" damping="5" axis="1 0 0"/>
      <geom name="button_plate" size="0.012 0.06 0.06" type="box" contype="1" conaffinity="1" rgba="0.1 0.3 0.8 1" mass="0.1"/>
      <geom name="button_symbol" size="0.001 0.03 0.03" pos="-0.0125 0 0" type="box" rgba="0.95 0.95 0.95 1"/>
    </body>
    <body name="trash_trash0" pos="3.23108 -0.321111 0.029" quat="0.706331 -0.0331178 0.706331 0.0331178">
      <joint name="trash_trash0_free" type="free"/>
      <geom name="trash_trash0" size="0.028 0.04" type="capsule" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.185893 0.268514 0.855209 1" mass="0.05"/>
    </body>
    <body name="shelf_item0" pos="8.65466 3.58329 0.821">
      <joint name="shelf_item0_free" type="free"/>
      <geom name="shelf_item0" size="0.03 0.018 0.07" type="box" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.184956 0.606113 0.20098 1" mass="0.15"/>
    </body>
    <body name="shelf_item1" pos="8.65807 3.84618 1.036">
      <joint name="shelf_item1_free" type="free"/>
      <geom name="shelf_item1" size="0.035" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.943211 0.838753 0.0528848 1" mass="0.06"/>
    </body>
    <body name="table_obj0" pos="0.371614 4.95247 0.463345" quat="0.990156 0 0 -0.139968">
      <joint name="table_obj0_free" type="free"/>
      <geom name="table_obj0" size="0.03 0.02 0.03" type="box" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.191991 0.326448 0.802792 1" mass="0.12"/>
    </body>
    <body name="table_obj1" pos="0.422042 5.09667 0.458345" quat="0.995945 0 0 0.0899692">
      <joint name="table_obj1_free" type="free"/>
      <geom name="table_obj1" size="0.025 0.025 0.025" type="box" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.983485 0.828951 0.0663922 1" mass="0.1"/>
    </body>
    <body name="toys_obj0" pos="5.64978 4.84031 0.031" quat="0.989643 0 0 -0.14355">
      <joint name="toys_obj0_free" type="free"/>
      <geom name="toys_obj0" size="0.03 0.02 0.03" type="box" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.983672 0.753148 0.100571 1" mass="0.12"/>
    </body>
    <body name="toys_obj1" pos="5.64904 4.7205 0.031" quat="0.998738 0 0 0.0502298">
      <joint name="toys_obj1_free" type="free"/>
      <geom name="toys_obj1" size="0.03" contype="1" conaffinity="1" condim="4" friction="1.2 0.02 0.002" solref="0.01" rgba="0.129404 0.337876 0.802429 1" mass="0.08"/>
    </body>
    <geom name="second_bin_bottom" size="0.138 0.138 0.008" pos="2.78485 4.26819 0.008" type="box" contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <geom name="second_bin_wall_px" size="0.008 0.138 0.09" pos="2.92285 4.26819 0.09" type="box" contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <geom name="second_bin_wall_nx" size="0.008 0.138 0.09" pos="2.64685 4.26819 0.09" type="box" contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <geom name="second_bin_wall_py" size="0.138 0.008 0.09" pos="2.78485 4.40619 0.09" type="box" contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <geom name="second_bin_wall_ny" size="0.138 0.008 0.09" pos="2.78485 4.13019 0.09" type="box" contype="1" conaffinity="1" friction="1 0.005 0.0001" rgba="0.25 0.25 0.3 1"/>
    <geom name="shelf_board0" size="0.13 0.42 0.01" pos="8.69628 3.6 0.74" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="shelf_board1" size="0.13 0.42 0.01" pos="8.69628 3.6 0.99" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="shelf_roof" size="0.13 0.42 0.01" pos="8.69628 3.6 1.3" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="shelf_side0" size="0.13 0.01 0.65" pos="8.69628 3.17 0.65" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="shelf_side1" size="0.13 0.01 0.65" pos="8.69628 4.03 0.65" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="shelf_back" size="0.01 0.42 0.65" pos="8.83628 3.6 0.65" type="box" contype="1" conaffinity="1" rgba="0.65 0.5 0.35 1"/>
    <geom name="table_top" size="0.3 0.45 0.02" pos="0.55 4.951 0.412345" type="box" contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
    <geom name="table_leg0" size="0.025 0.025 0.196172" pos="0.81 5.361 0.196172" type="box" contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
    <geom name="table_leg1" size="0.025 0.025 0.196172" pos="0.81 4.541 0.196172" type="box" contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
    <geom name="table_leg2" size="0.025 0.025 0.196172" pos="0.29 5.361 0.196172" type="box" contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
    <geom name="table_leg3" size="0.025 0.025 0.196172" pos="0.29 4.541 0.196172" type="box" contype="1" conaffinity="1" rgba="0.55 0.4 0.25 1"/>
    <geom name="frame_hinge" size="0.05 0.03 0.85" pos="9.01 0.760278 0.85" type="box" contype="1" conaffinity="1" rgba="0.9 0.9 0.88 1"/>
    <geom name="frame_free" size="0.05 0.03 0.85" pos="9.01 0.0772551 0.85" type="box" contype="1" conaffinity="1" rgba="0.9 0.9 0.88 1"/>
    <geom name="frame_top" size="0.05 0.371511 0.05" pos="9.01 0.418767 1.7" type="box" contype="1" conaffinity="1" rgba="0.9 0.9 0.88 1"/>
    <geom name="wall_hinge" size="0.03 0.5 1" pos="9.03 1.29028 1" type="box" rgba="0.9 0.9 0.88 1"/>
    <geom name="wall_free" size="0.03 0.5 1" pos="9.03 -0.452745 1" type="box" rgba="0.9 0.9 0.88 1"/>
    <geom name="post" size="0.05 0.16 0.544429" pos="8.95 -0.371787 0.544429" type="box" contype="1" conaffinity="1" rgba="0.6 0.6 0.62 1"/>
  </worldbody>

  <equality>
    <joint joint1="finger_right" joint2="finger_left" solref="0.005"/>
  </equality>

  <actuator>
    <general name="FR_hip" class="hip" joint="FR_hip_joint"/>
    <general name="FR_thigh" class="thigh" joint="FR_thigh_joint"/>
    <general name="FR_calf" class="calf" joint="FR_calf_joint"/>
    <general name="FL_hip" class="hip" joint="FL_hip_joint"/>
    <general name="FL_thigh" class="thigh" joint="FL_thigh_joint"/>
    <general name="FL_calf" class="calf" joint="FL_calf_joint"/>
    <general name="RR_hip" class="hip" joint="RR_hip_joint"/>
    <general name="RR_thigh" class="thigh" joint="RR_thigh_joint"/>
    <general name="RR_calf" class="calf" joint="RR_calf_joint"/>
    <general name="RL_hip" class="hip" joint="RL_hip_joint"/>
    <general name="RL_thigh" class="thigh" joint="RL_thigh_joint"/>
    <general name="RL_calf" class="calf" joint="RL_calf_joint"/>
    <general name="z1_waist" class="arm" joint="z1_waist" ctrlrange="-2.618 2.618"/>
    <general name="z1_shoulder" class="arm" joint="z1_shoulder" ctrlrange="0 2.9671" forcerange="-60 60"/>
    <general name="z1_elbow" class="arm" joint="z1_elbow" ctrlrange="-2.8798 0"/>
    <general name="z1_wrist_angle" class="arm" joint="z1_wrist_angle" ctrlrange="-1.5184 1.5184"/>
    <general name="z1_forearm_roll" class="arm" joint="z1_forearm_roll" ctrlrange="-1.3439 1.3439"/>
    <general name="z1_wrist_rotate" class="arm" joint="z1_wrist_rotate" ctrlrange="-2.7925 2.7925"/>
    <general name="gripper" joint="finger_left" ctrlrange="0 0.04" forcerange="-30 30" input="pos" biastype="affine" gainprm="600" biasprm="0 -600 -20"/>
  </actuator>

  <sensor>
    <gyro site="imu" name="gyro"/>
    <accelerometer site="imu" name="accelerometer"/>
    <framequat objtype="site" objname="imu" name="trunk_quat"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.516 1 0 0 0 -0.2 0.8 -1.5 0.2 0.8 -1.5 -0.2 0.8 -1.5 0.2 0.8 -1.5 0 1.48 -0.63 -0.84 0 0 0.04 0.04 0 0 3.23108 -0.321111 0.029 0.706331 -0.0331178 0.706331 0.0331178 8.65466 3.58329 0.821 1 0 0 0 8.65807 3.84618 1.036 1 0 0 0 0.371614 4.95247 0.463345 0.990156 0 0 -0.139968 0.422042 5.09667 0.458345 0.995945 0 0 0.0899692 5.64978 4.84031 0.031 0.989643 0 0 -0.14355 5.64904 4.7205 0.031 0.998738 0 0 0.0502298" ctrl="-0.2 0.8 -1.5 0.2 0.8 -1.5 -0.2 0.8 -1.5 0.2 0.8 -1.5 0 1.48 -0.63 -0.84 0 0 0.04"/>
  </keyframe>
</mujoco>
