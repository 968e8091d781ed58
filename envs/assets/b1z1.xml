<!--
  Unitree-B1-class quadruped with a Z1-class 6-DoF arm and a parallel two-finger gripper.
  Hand-written from public specs; every figure below comes from ../shared/ROBOT_SPEC.md, whose sources are:
    [VBC]   Ericonaldo/visual_wholebody low-level/resources/robots/b1z1/urdf/b1z1.urdf (HEAD 8f527b9)
    [UR-B1] unitreerobotics/unitree_ros robots/b1_description/xacro/b1.urdf
    [UR-Z1] unitreerobotics/unitree_ros robots/z1_description/xacro/z1.urdf + const.xacro
    [VBC-cfg] visual_wholebody low-level/legged_gym/envs/manip_loco/b1z1_config.py (gains, default pose)
  Design choices (not from a spec, stated so they can be changed):
    * Primitive collision geoms only (box/capsule/sphere); no box-cylinder or box-ellipsoid pairs (MJX).
    * Ground contacts: the training env keeps only the four foot spheres (envs/robot.py:robot_spec
      with collisions="feet"); scenes use collisions="full".
    * Position actuators = a PD law with torque clipped to the URDF effort (legs Kp 300, Kd 6 -- see the
      leg class; arm Kp 400, Kd 40 as VBC's sim position drive), with implicitfast integration so the
      stiff servos stay stable at dt 5 ms.
    * Joint armature 0.01 (legs) / 0.005 (arm): an assumed rotor reflected inertia (no public figure);
      it stabilises the small distal links at the 5 ms step.
    * Parallel gripper (the issue asks for one) instead of Z1's one-jaw gripper: same total mass as
      Z1's stator + mover (0.526 + 0.276 kg, [UR-Z1]).
-->
<mujoco model="b1z1">
  <compiler angle="radian" autolimits="true"/>
  <!-- [VBC-cfg] sim dt 0.005, decimation 4 -> 50 Hz policy. Solver iterations are set per use in
       envs/robot.py (training: few iterations; see docs/notes/solver-settings.md). -->
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" iterations="50" ls_iterations="20"/>
  <size memory="2M"/>

  <visual>
    <!-- Shadows/reflections/multisampling off: 5-50x faster offscreen rendering on Mesa (FACTS.md). -->
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="0.8 0.02 0.01" rgba="0.25 0.25 0.28 1"/>
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" rgba="0.8 0.3 0.3 0.4"/>
    </default>
    <default class="foot">
      <!-- [VBC] foot sphere r 0.04 -->
      <geom type="sphere" size="0.04" contype="1" conaffinity="1" condim="3" friction="1.0 0.02 0.01"
            priority="1" solref="0.02 1" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="leg">
      <joint damping="0" armature="0.01" frictionloss="0"/>
      <!-- [VBC-cfg] uses leg PD Kp 80, Kd 2 with a policy that learns target offsets. At VBC's default
           stance the splayed hips need ~32 N.m each; with Kp 80 a PD stand (no policy) sags from 0.516 m
           to 0.24 m and rests on its thighs (measured, C MuJoCo). Kp 300 / Kd 6 stands at 0.46 m.
           TaskConfig can set other gains (envs/robot.py:set_leg_gains). -->
      <position kp="300" kv="6"/>
      <default class="hip">
        <!-- [VBC] hip range, effort 91.0035 -->
        <joint axis="1 0 0" range="-0.75 0.75"/>
        <position ctrlrange="-0.75 0.75" forcerange="-91.0035 91.0035"/>
      </default>
      <default class="thigh">
        <joint axis="0 1 0" range="-1.0 3.5"/>
        <position ctrlrange="-1.0 3.5" forcerange="-93.33 93.33"/>
      </default>
      <default class="calf">
        <joint axis="0 1 0" range="-2.6 -0.6"/>
        <position ctrlrange="-2.6 -0.6" forcerange="-140 140"/>
      </default>
    </default>
    <default class="arm">
      <!-- [UR-Z1] damping 1 (joint 2: 2); friction loss left out (extra constraint rows in MJX) -->
      <joint damping="1" armature="0.005"/>
      <!-- [VBC] manip_loco.py arm position drive Kp 400, Kd 40; [UR-Z1] effort 30 (joint 2: 60) -->
      <position kp="400" kv="40" forcerange="-30 30"/>
    </default>
    <default class="finger">
      <joint type="slide" axis="0 1 0" range="0 0.04" damping="2" armature="0.01"/>
      <geom type="box" size="0.03 0.008 0.012" contype="1" conaffinity="1" condim="4" friction="1.5 0.05 0.01"
            rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"/>
    <!-- [VBC-cfg] init base z 0.5; level-trunk standing height ~0.516 with default legs. -->
    <body name="trunk" pos="0 0 0.516" childclass="leg">
      <freejoint name="root"/>
      <!-- [VBC] trunk mass 25.0, CoM and inertia -->
      <inertial pos="0.008987 0.002243 0.003013" mass="25.0"
                fullinertia="0.183142146 0.756327752 0.783777558 -0.001379002 -0.027956055 0.000193774"/>
      <!-- [VBC] collision box 0.647 x 0.3 x 0.15 -->
      <geom name="trunk_collision" class="collision" type="box" size="0.3235 0.15 0.075"/>
      <geom name="trunk_visual" type="box" size="0.3235 0.15 0.075" rgba="0.85 0.85 0.85 1"/>
      <!-- [VBC]/[UR-B1] IMU at the trunk origin -->
      <site name="imu" pos="0 0 0" size="0.01"/>
      <!-- Head RGB-D camera, Azure-Kinect-like: colour FOV 90 x 59 deg; mounted near [UR-B1] head_1
           (0.48883, 0, 0.0255), raised onto the trunk front and pitched 35 deg down so objects on the
           floor in front of the feet are in view (ground grasping, trash pick-up). -->
      <camera name="head_cam" pos="0.36 0 0.11" xyaxes="0 -1 0 0.5736 0 0.8192" fovy="59"/>
      <site name="head_cam_site" pos="0.36 0 0.11" size="0.01"/>

      <!-- Legs. [VBC] origins, axes, ranges; masses hip 2.1, thigh 3.934, calf 0.857, foot 0.05;
           CoMs and inertias of FR mirrored per ROBOT_SPEC.md section 2. -->
      <body name="FR_hip" pos="0.3455 -0.072 0">
        <inertial pos="-0.020298 -0.009758 0.000109" mass="2.1"
                  fullinertia="0.00406608 0.008775259 0.006060348 0.000288071 -4.371e-6 -1.811e-6"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.05 0.04" zaxis="1 0 0"/>
        <body name="FR_thigh" pos="0 -0.12675 0">
          <inertial pos="-0.000235 0.028704 -0.054169" mass="3.934"
                    fullinertia="0.044459086 0.046023457 0.008696078 -0.000128738 -0.002343913 -0.006032996"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh_collision" class="collision" type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <geom type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <body name="FR_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" mass="0.857"
                      fullinertia="0.015011003 0.015159462 0.000375749 5.2e-8 0.000250042 4.61e-7"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf_collision" class="collision" type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <geom type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <site name="FR_knee" pos="0 0 0" size="0.01"/>
            <body name="FR_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-5 3.2e-5 3.2e-5"/>
              <geom name="FR_foot" class="foot"/>
              <site name="FR_foot" pos="0 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.3455 0.072 0">
        <inertial pos="-0.020298 0.009758 0.000109" mass="2.1"
                  fullinertia="0.00406608 0.008775259 0.006060348 -0.000288071 -4.371e-6 1.811e-6"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.05 0.04" zaxis="1 0 0"/>
        <body name="FL_thigh" pos="0 0.12675 0">
          <inertial pos="-0.000235 -0.028704 -0.054169" mass="3.934"
                    fullinertia="0.044459086 0.046023457 0.008696078 0.000128738 -0.002343913 0.006032996"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh_collision" class="collision" type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <geom type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <body name="FL_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" mass="0.857"
                      fullinertia="0.015011003 0.015159462 0.000375749 5.2e-8 0.000250042 4.61e-7"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf_collision" class="collision" type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <geom type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <site name="FL_knee" pos="0 0 0" size="0.01"/>
            <body name="FL_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-5 3.2e-5 3.2e-5"/>
              <geom name="FL_foot" class="foot"/>
              <site name="FL_foot" pos="0 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.3455 -0.072 0">
        <inertial pos="0.020298 -0.009758 0.000109" mass="2.1"
                  fullinertia="0.00406608 0.008775259 0.006060348 -0.000288071 4.371e-6 -1.811e-6"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.05 0.04" zaxis="1 0 0"/>
        <body name="RR_thigh" pos="0 -0.12675 0">
          <inertial pos="-0.000235 0.028704 -0.054169" mass="3.934"
                    fullinertia="0.044459086 0.046023457 0.008696078 -0.000128738 -0.002343913 -0.006032996"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh_collision" class="collision" type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <geom type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <body name="RR_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" mass="0.857"
                      fullinertia="0.015011003 0.015159462 0.000375749 5.2e-8 0.000250042 4.61e-7"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf_collision" class="collision" type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <geom type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <site name="RR_knee" pos="0 0 0" size="0.01"/>
            <body name="RR_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-5 3.2e-5 3.2e-5"/>
              <geom name="RR_foot" class="foot"/>
              <site name="RR_foot" pos="0 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.3455 0.072 0">
        <inertial pos="0.020298 0.009758 0.000109" mass="2.1"
                  fullinertia="0.00406608 0.008775259 0.006060348 0.000288071 4.371e-6 1.811e-6"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.05 0.04" zaxis="1 0 0"/>
        <body name="RL_thigh" pos="0 0.12675 0">
          <inertial pos="-0.000235 -0.028704 -0.054169" mass="3.934"
                    fullinertia="0.044459086 0.046023457 0.008696078 0.000128738 -0.002343913 0.006032996"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh_collision" class="collision" type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <geom type="box" size="0.175 0.025 0.04" pos="0 0 -0.175" euler="0 1.5708 0"/>
          <body name="RL_calf" pos="0 0 -0.35">
            <inertial pos="0.005237 0 -0.202805" mass="0.857"
                      fullinertia="0.015011003 0.015159462 0.000375749 5.2e-8 0.000250042 4.61e-7"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf_collision" class="collision" type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <geom type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.31"/>
            <site name="RL_knee" pos="0 0 0" size="0.01"/>
            <body name="RL_foot" pos="0 0 -0.35">
              <inertial pos="0 0 0" mass="0.05" diaginertia="3.2e-5 3.2e-5 3.2e-5"/>
              <geom name="RL_foot" class="foot"/>
              <site name="RL_foot" pos="0 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>

      <!-- Z1 arm. [VBC] mount: trunk -> link00 fixed at (0.3, 0, 0.09). [UR-Z1] masses, CoMs, inertias,
           joint origins/axes/ranges (UR-Z1 ranges: the real arm's). -->
      <body name="link00" pos="0.3 0 0.09" childclass="arm">
        <inertial pos="-0.00334984 -0.00013615 0.02495843" mass="0.47247481"
                  fullinertia="0.00037937 0.00041521 0.00053066 -3.5e-7 -1.037e-5 -9.9e-7"/>
        <site name="arm_base" pos="0 0 0" size="0.01"/>
        <geom type="cylinder" size="0.045 0.03" pos="0 0 0.03" rgba="0.2 0.2 0.2 1"/>
        <body name="link01" pos="0 0 0.0585">
          <inertial pos="2.47e-6 -0.00025198 0.02317169" mass="0.67332551"
                    fullinertia="0.00128328 0.00071931 0.00083936 -6e-8 -4e-7 5e-7"/>
          <joint name="z1_waist" axis="0 0 1" range="-2.618 2.618"/>
          <geom type="cylinder" size="0.04 0.025" pos="0 0 0.02" rgba="0.2 0.2 0.2 1"/>
          <body name="link02" pos="0 0 0.045">
            <inertial pos="-0.11012601 0.00240029 0.00158266" mass="1.19132258"
                      fullinertia="0.00102138 0.02429457 0.02466114 0.00062358 5.13e-6 -2.1e-6"/>
            <joint name="z1_shoulder" axis="0 1 0" range="0 2.9671" damping="2"/>
            <geom name="link02_collision" class="collision" type="capsule" size="0.03" fromto="-0.02 0 0 -0.33 0 0"/>
            <geom type="capsule" size="0.03" fromto="-0.02 0 0 -0.33 0 0" rgba="0.85 0.85 0.85 1"/>
            <body name="link03" pos="-0.35 0 0">
              <inertial pos="0.10609208 -0.00541815 0.03476383" mass="0.83940874"
                        fullinertia="0.00108061 0.00954238 0.00886621 -8.669e-5 -0.00208102 -1.332e-5"/>
              <joint name="z1_elbow" axis="0 1 0" range="-2.8798 0"/>
              <geom name="link03_collision" class="collision" type="capsule" size="0.025" fromto="0.02 0 0.01 0.2 0 0.055"/>
              <geom type="capsule" size="0.025" fromto="0.02 0 0.01 0.2 0 0.055" rgba="0.85 0.85 0.85 1"/>
              <site name="elbow_probe" pos="0 0 0" size="0.03"/>
              <site name="forearm_probe" pos="0.11 0 0.03" size="0.03"/>
              <body name="link04" pos="0.218 0 0.057">
                <inertial pos="0.04366681 0.00364738 -0.00170192" mass="0.56404563"
                          fullinertia="0.00031576 0.00092996 0.00097912 8.13e-5 4.091e-5 -5.96e-6"/>
                <joint name="z1_wrist_angle" axis="0 1 0" range="-1.5184 1.5184"/>
                <geom type="capsule" size="0.025" fromto="0 0 0 0.06 0 0" rgba="0.2 0.2 0.2 1"/>
                <body name="link05" pos="0.07 0 0">
                  <inertial pos="0.03121533 0 0.00646316" mass="0.38938492"
                            fullinertia="0.00017605 0.00055896 0.0005386 4e-7 5.689e-5 -1.3e-7"/>
                  <joint name="z1_forearm_roll" axis="0 0 1" range="-1.3439 1.3439"/>
                  <geom type="capsule" size="0.024" fromto="0 0 0 0.045 0 0" rgba="0.2 0.2 0.2 1"/>
                  <body name="link06" pos="0.0492 0 0">
                    <inertial pos="0.0241569 -0.00017355 -0.00143876" mass="0.28875807"
                              fullinertia="0.00018328 0.0001475 0.0001468 1.22e-6 5.4e-7 8e-8"/>
                    <joint name="z1_wrist_rotate" axis="1 0 0" range="-2.7925 2.7925"/>
                    <geom type="cylinder" size="0.03 0.02" pos="0.02 0 0" zaxis="1 0 0" rgba="0.2 0.2 0.2 1"/>
                    <!-- Wrist RGB-D camera, D405-like: FOV 87 x 58 deg; above the gripper, looking along
                         the gripper (+x of link06), pitched 20 deg down to see the fingers. -->
                    <camera name="wrist_cam" pos="0.04 0 0.055" xyaxes="0 -1 0 0.342 0 0.9397" fovy="58"/>
                    <!-- Gripper stator at link06 + (0.051, 0, 0) [UR-Z1]; mass 0.526 [UR-Z1 gripperStator]. -->
                    <body name="gripper" pos="0.051 0 0">
                      <inertial pos="0.04764427 -0.00035819 -0.00249162" mass="0.52603655"
                                diaginertia="0.00038683 0.00068614 0.00066293"/>
                      <geom name="gripper_palm_collision" class="collision" type="box" size="0.03 0.05 0.02" pos="0.03 0 0"/>
                      <geom type="box" size="0.03 0.05 0.02" pos="0.03 0 0" rgba="0.3 0.3 0.3 1"/>
                      <site name="gripper_probe" pos="0.03 0 0" size="0.04"/>
                      <!-- Grasp centre between the finger pads; [VBC] ee_gripper_link is stator + 0.135. -->
                      <site name="ee" pos="0.1 0 0" size="0.012" rgba="1 0 0 1"/>
                      <!-- Two fingers, 0.138 kg each = [UR-Z1] gripperMover 0.276 split in two. -->
                      <body name="finger_left" pos="0.1 0 0">
                        <inertial pos="0 0.008 0" mass="0.13810651" diaginertia="5e-5 5e-5 5e-5"/>
                        <joint name="finger_left" class="finger" axis="0 1 0"/>
                        <geom name="finger_left" class="finger" pos="0 0.008 0"/>
                      </body>
                      <body name="finger_right" pos="0.1 0 0">
                        <inertial pos="0 -0.008 0" mass="0.13810651" diaginertia="5e-5 5e-5 5e-5"/>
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
  </worldbody>

  <equality>
    <!-- The two fingers move together (one actuator drives the left one). -->
    <joint joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="hip"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="thigh"/>
    <position name="FR_calf" joint="FR_calf_joint" class="calf"/>
    <position name="FL_hip" joint="FL_hip_joint" class="hip"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="thigh"/>
    <position name="FL_calf" joint="FL_calf_joint" class="calf"/>
    <position name="RR_hip" joint="RR_hip_joint" class="hip"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="thigh"/>
    <position name="RR_calf" joint="RR_calf_joint" class="calf"/>
    <position name="RL_hip" joint="RL_hip_joint" class="hip"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="thigh"/>
    <position name="RL_calf" joint="RL_calf_joint" class="calf"/>
    <position name="z1_waist" joint="z1_waist" class="arm" ctrlrange="-2.618 2.618"/>
    <position name="z1_shoulder" joint="z1_shoulder" class="arm" ctrlrange="0 2.9671" forcerange="-60 60"/>
    <position name="z1_elbow" joint="z1_elbow" class="arm" ctrlrange="-2.8798 0"/>
    <position name="z1_wrist_angle" joint="z1_wrist_angle" class="arm" ctrlrange="-1.5184 1.5184"/>
    <position name="z1_forearm_roll" joint="z1_forearm_roll" class="arm" ctrlrange="-1.3439 1.3439"/>
    <position name="z1_wrist_rotate" joint="z1_wrist_rotate" class="arm" ctrlrange="-2.7925 2.7925"/>
    <!-- Gripper: 0 = closed, 0.04 m = open per finger; force limit [UR-Z1] gripper effort 30 N.m
         over a ~0.1 m lever, taken as 30 N at the finger. -->
    <position name="gripper" joint="finger_left" kp="600" kv="20" ctrlrange="0 0.04" forcerange="-30 30"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="trunk_quat" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- [VBC-cfg] default pose: hip +0.2 left / -0.2 right, thigh 0.8, calf -1.5; arm waist 0,
         shoulder 1.48, elbow -0.63, wrist_angle -0.84, forearm_roll 0; wrist_rotate 0 here (VBC's
         1.57 is for Z1's one-jaw gripper; our parallel jaws open horizontally at 0); gripper open. -->
    <key name="home"
         qpos="0 0 0.516 1 0 0 0
               -0.2 0.8 -1.5  0.2 0.8 -1.5  -0.2 0.8 -1.5  0.2 0.8 -1.5
               0 1.48 -0.63 -0.84 0 0
               0.04 0.04"
         ctrl="-0.2 0.8 -1.5  0.2 0.8 -1.5  -0.2 0.8 -1.5  0.2 0.8 -1.5
               0 1.48 -0.63 -0.84 0 0  0.04"/>
  </keyframe>
</mujoco>
