<mujoco model="arm7dof">
  <!-- A 7-DOF redundant arm written for mjnmpc from published parameters: the kinematics, joint
       limits and identified inertials of the Franka Emika Panda, driven by the DC servomotor of
       Jasour & Farrokhi's Table III on every joint. No meshes, no gripper: capsules only.
       A complete scene on its own (floor, lights, camera).

       Sources (every number below cites one of these):
       [FCI]   Franka Control Interface documentation, "Robot and interface specifications":
               https://frankaemika.github.io/docs/control_parameters.html ; read in its source,
               github.com/frankaemika/docs: source/control_parameters.rst (table "Denavit-Hartenberg
               parameters") and source/control-parameters-joint-panda.csv ("Limits for Panda").
       [GAZ]   C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic
               Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters
               Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019; Supplementary material
               (revised version, Oct. 15th 2019), Tables VIII (masses, CoMs) and IX (inertia
               tensors), column p-hat ("our approach"). Read in github.com/marcocognetti/
               FrankaEmikaPandaDynModel @24d85ce: pdf/RA-L_2019_PandaDynIdent_SUPPLEMENTARY_MATERIAL.pdf;
               the same numbers are in matlab/ConvertDynPars2VREP/DynPars2VREP.m there and in
               github.com/frankaemika/franka_ros @c11f000: franka_description/robots/common/inertial.yaml.
               CoMs and tensors are in the link's (modified) DH frame; the tensors are about the CoM,
               axes parallel to that frame (parameters_retrieval/README.txt: "inertia tensors
               expressed w.r.t. the CoM frames"; DynPars2VREP.m shifts them with Steiner's theorem).
       [ROS]   github.com/frankaemika/franka_ros @c11f000, franka_description/robots/common/:
               franka_arm.xacro (joint origins = the DH table; self-collision capsules),
               franka_hand.xacro (tcp_xyz="0 0 0.1034"), franka_robot.xacro (hand on the flange,
               rpy 0 0 -pi/4, no offset), and the collision hulls meshes/collision/link*.stl.
       [JF]    Jasour & Farrokhi, Table III (mjnmpc.params.MotorParams): R_a = 6.51 ohm,
               K_E = 0.7 V s/rad, K_T = 0.5 N m/A, B_m = 64e-4 N m s/rad, J_m = 0.2 kg m^2,
               V_max = 24 V; gear ratios 1/100 (proximal) and 1/10 (distal).

       Body frames are the DH frames (Craig's modified convention, [FCI]):
       T_{i-1,i} = RotX(alpha_i) TransX(a_i) RotZ(theta_i) TransZ(d_i), so body i has
       pos = (a_i, -sin(alpha_i) d_i, cos(alpha_i) d_i), quat = RotX(alpha_i), and a hinge about its
       local z. quat="1 -1 0 0" is RotX(-pi/2) and "1 1 0 0" is RotX(+pi/2), exactly: the compiler
       normalises them to (cos(pi/4), -/+sin(pi/4), 0, 0).

       Names: Panda joint k <-> the k-th body below: 1 shoulder_pan, 2 shoulder_lift,
       3 upper_arm_roll, 4 elbow, 5 forearm_roll, 6 wrist_pitch, 7 wrist_roll. -->
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="RK4"/>

  <!-- Frames the arm and the space in front of it (+x); see the camera "workspace". -->
  <statistic center="0.25 0 0.48" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-20" offwidth="1280" offheight="960"/>
    <quality offsamples="4"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="64" height="384"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <default>
    <default class="arm7dof">
      <joint axis="0 0 1"/>
      <default class="visual">
        <!-- density 0: visual geoms carry no mass (every moving body has an explicit inertial). -->
        <geom type="capsule" size="0.06" contype="0" conaffinity="0" group="2" density="0"
              rgba="0.92 0.92 0.92 1"/>
        <default class="visual_dark">
          <!-- Joint housings, drawn 2 mm fatter than their collision capsules so that caps which
               coincide with a neighbour's (forearm and wrist both end at joint 6) do not z-fight. -->
          <geom size="0.062" rgba="0.25 0.25 0.28 1"/>
        </default>
      </default>
      <default class="collision">
        <!-- Links collide with obstacles and the floor (conaffinity 1), not with each other.
             Radius 0.06 m: the Panda's own self-collision capsules are r = 0.06 m on links 0-5,
             0.05 on link 6 and 0.04 on link 7 ([ROS] franka_arm.xacro, before its 0.03 m safety
             distance), and its collision hulls (meshes/collision/link*.stl) are about 0.055 m in
             radius around the joint axes. Checked against those hulls over 300 postures: links 3
             and 4 lie wholly inside the capsules; the worst protrusions are 33 mm on link 5 (the
             slender strut at y5 = 0.09 m), 11 mm on link 6 and 30 mm on link 7 (a lateral bulge
             near the flange, hull radius 0.09 m). Links 1 and 2 (the column and the joint-2 housing) get no capsule
             of their own: their hulls stay within 0.21 m of the base axis and below z = 0.54 m,
             away from the workspace in front, and stick out of the capsules by up to 140 and 70 mm. -->
        <geom type="capsule" size="0.06" contype="1" conaffinity="0" group="3"/>
      </default>
      <!-- [JF] motor, joint side (Eq. 7 divided by r^2, L_a neglected), r = 1/100:
           armature = J_m/r^2 = 0.2/(1/100)^2 [kg m^2];
           damping = (B_m + K_E K_T/R_a)/r^2 = (64e-4 + 0.7*0.5/6.51)*100^2 [N m s/rad];
           gear = K_T/(r R_a) = 0.5/(0.01*6.51) [N m/V]; ctrl is the armature voltage, |V| <= 24.
           Stall torque K_T V_max/(r R_a) = 184.33179723502303 N m. -->
      <default class="motor_1to100">
        <joint armature="2000.0" damping="601.6344086021505"/>
        <motor gear="7.680491551459292" ctrlrange="-24 24"/>
      </default>
      <!-- Same [JF] motor with r = 1/10: armature = 0.2*10^2, damping = (64e-4 + 0.7*0.5/6.51)*10^2,
           gear = 0.5/(0.1*6.51). Stall torque 18.433179723502302 N m. -->
      <default class="motor_1to10">
        <joint armature="19.999999999999996" damping="6.016344086021505"/>
        <motor gear="0.7680491551459293" ctrlrange="-24 24"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <!-- The floor is the base plane: the Panda's link0 frame sits on its mounting surface. -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="1"/>
    <!-- Looks from the front right (azimuth -45 deg, 20 deg down) at (0.25, 0, 0.48) from 1.5 m: the
         arm and the region x ~ 0.5 m, |y| <= 0.2 m, z = 0.3-0.7 m in front of it. -->
    <camera name="workspace" pos="1.245 -0.995 0.998" xyaxes="0.707 0.707 0 -0.244 0.244 0.939"/>

    <body name="base_link" childclass="arm7dof">
      <!-- Panda link0 (fixed, visual only): its hull spans x -0.154..0.072, y +-0.095,
           z 0..0.14 m ([ROS] meshes/collision/link0.stl). -->
      <geom name="base_visual" class="visual_dark" type="cylinder" size="0.11 0.07" pos="-0.04 0 0.07"/>

      <!-- DH row 1 [FCI]: a = 0, d = 0.333, alpha = 0. -->
      <body name="shoulder_pan_link" pos="0 0 0.333">
        <!-- [GAZ] link 1: m = 4.970684 kg; c = (3.875e-03, 2.081e-03, *) m, c_1z is "don't care"
             (it does not enter the dynamics), here -0.04762 as in [ROS] inertial.yaml;
             I (about the CoM) xx yy zz xy xz yz = 7.0337e-01 7.0661e-01 9.1170e-03
             -1.3900e-04 6.7720e-03 1.9169e-02 kg m^2. -->
        <inertial pos="3.875e-03 2.081e-03 -0.04762" mass="4.970684"
                  fullinertia="7.0337e-01 7.0661e-01 9.1170e-03 -1.3900e-04 6.7720e-03 1.9169e-02"/>
        <!-- [FCI] Limits for Panda: q1 in [-2.8973, 2.8973] rad. -->
        <joint name="shoulder_pan_joint" class="motor_1to100" range="-2.8973 2.8973"/>
        <!-- The column from the top of link0 (z1 = 0.14 - 0.333) up to below the shoulder. -->
        <geom name="shoulder_pan_visual" class="visual" type="cylinder" size="0.055"
              fromto="0 0 -0.193 0 0 -0.06"/>

        <!-- DH row 2 [FCI]: a = 0, d = 0, alpha = -pi/2. -->
        <body name="shoulder_lift_link" quat="1 -1 0 0">
          <!-- [GAZ] link 2: m = 0.646926 kg; c = (-3.141e-03, -2.872e-02, 3.495e-03) m;
               I xx yy zz xy xz yz = 7.9620e-03 2.8110e-02 2.5995e-02 -3.9250e-03 1.0254e-02
               7.0400e-04 kg m^2 (A + B - C = 1.7e-06 kg m^2: feasible, barely). -->
          <inertial pos="-3.141e-03 -2.872e-02 3.495e-03" mass="0.646926"
                    fullinertia="7.9620e-03 2.8110e-02 2.5995e-02 -3.9250e-03 1.0254e-02 7.0400e-04"/>
          <!-- [FCI]: q2 in [-1.7628, 1.7628] rad. -->
          <joint name="shoulder_lift_joint" class="motor_1to100" range="-1.7628 1.7628"/>
          <!-- The shoulder housing along the joint-2 axis, as [ROS]'s link2 capsule (length 0.12). -->
          <geom name="shoulder_lift_visual" class="visual_dark" fromto="0 0 -0.06 0 0 0.06"/>

          <!-- DH row 3 [FCI]: a = 0, d = 0.316, alpha = pi/2: pos (0, -sin(pi/2) 0.316, 0). -->
          <body name="upper_arm_link" pos="0 -0.316 0" quat="1 1 0 0">
            <!-- [GAZ] link 3: m = 3.228604 kg; c = (2.7518e-02, 3.9252e-02, -6.6502e-02) m;
                 I xx yy zz xy xz yz = 3.7242e-02 3.6155e-02 1.0830e-02 -4.7610e-03 -1.1396e-02
                 -1.2805e-02 kg m^2. -->
            <inertial pos="2.7518e-02 3.9252e-02 -6.6502e-02" mass="3.228604"
                      fullinertia="3.7242e-02 3.6155e-02 1.0830e-02 -4.7610e-03 -1.1396e-02 -1.2805e-02"/>
            <!-- [FCI]: q3 in [-2.8973, 2.8973] rad. -->
            <joint name="upper_arm_roll_joint" class="motor_1to100" range="-2.8973 2.8973"/>
            <!-- From joint 2 (d3 = 0.316 below, on the joint-3 axis) to the elbow level: the upper
                 arm of links 2 and 3. It lies on the joint-3 axis, so it is the same in link 2. -->
            <geom name="upper_arm_collision" class="collision" fromto="0 0 -0.316 0 0 0"/>
            <geom name="upper_arm_visual" class="visual" fromto="0 0 -0.316 0 0 0"/>

            <!-- DH row 4 [FCI]: a = 0.0825, d = 0, alpha = pi/2. -->
            <body name="elbow_link" pos="0.0825 0 0" quat="1 1 0 0">
              <!-- [GAZ] link 4: m = 3.587895 kg; c = (-5.317e-02, 1.04419e-01, 2.7454e-02) m;
                   I xx yy zz xy xz yz = 2.5853e-02 1.9552e-02 2.8323e-02 7.7960e-03 -1.3320e-03
                   8.6410e-03 kg m^2. -->
              <inertial pos="-5.317e-02 1.04419e-01 2.7454e-02" mass="3.587895"
                        fullinertia="2.5853e-02 1.9552e-02 2.8323e-02 7.7960e-03 -1.3320e-03 8.6410e-03"/>
              <!-- [FCI]: q4 in [-3.0718, -0.0698] rad (q4 = 0 is outside the range). -->
              <joint name="elbow_joint" class="motor_1to100" range="-3.0718 -0.0698"/>
              <!-- The elbow housing around the joint-4 axis: links 3 and 4's hulls span
                   z4 = -0.111..0.111 m at radius 0.055 m about it ([ROS] link3.stl, link4.stl);
                   this is [ROS]'s own link4 capsule (centred, length 0.12, r 0.06). It bridges the
                   0.0825 m offsets a4 and a5 to the upper-arm and forearm axes. -->
              <geom name="elbow_collision" class="collision" fromto="0 0 -0.06 0 0 0.06"/>
              <geom name="elbow_visual" class="visual_dark" fromto="0 0 -0.06 0 0 0.06"/>

              <!-- DH row 5 [FCI]: a = -0.0825, d = 0.384, alpha = -pi/2: pos (-0.0825, 0.384, 0). -->
              <body name="forearm_link" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <!-- [GAZ] link 5: m = 1.225946 kg; c = (-1.1953e-02, 4.1065e-02, -3.8437e-02) m;
                     I xx yy zz xy xz yz = 3.5549e-02 2.9474e-02 8.6270e-03 -2.1170e-03 -4.0370e-03
                     2.2900e-04 kg m^2. -->
                <inertial pos="-1.1953e-02 4.1065e-02 -3.8437e-02" mass="1.225946"
                          fullinertia="3.5549e-02 2.9474e-02 8.6270e-03 -2.1170e-03 -4.0370e-03 2.2900e-04"/>
                <!-- [FCI]: q5 in [-2.8973, 2.8973] rad. -->
                <joint name="forearm_roll_joint" class="motor_1to10" range="-2.8973 2.8973"/>
                <!-- From the elbow (d5 = 0.384 below, on the joint-5 axis) to joint 6 (this frame's
                     origin, where the joint-5 and joint-6 axes meet). -->
                <geom name="forearm_collision" class="collision" fromto="0 0 -0.384 0 0 0"/>
                <geom name="forearm_visual" class="visual" fromto="0 0 -0.384 0 0 0"/>

                <!-- DH row 6 [FCI]: a = 0, d = 0, alpha = pi/2. -->
                <body name="wrist_link" quat="1 1 0 0">
                  <!-- [GAZ] link 6: m = 1.666555 kg; c = (6.0149e-02, -1.4117e-02, -1.0517e-02) m;
                       I xx yy zz xy xz yz = 1.9640e-03 4.3540e-03 5.4330e-03 1.0900e-04 -1.1580e-03
                       3.4100e-04 kg m^2. -->
                  <inertial pos="6.0149e-02 -1.4117e-02 -1.0517e-02" mass="1.666555"
                            fullinertia="1.9640e-03 4.3540e-03 5.4330e-03 1.0900e-04 -1.1580e-03 3.4100e-04"/>
                  <!-- [FCI]: q6 in [-0.0175, 3.7525] rad. -->
                  <joint name="wrist_pitch_joint" class="motor_1to10" range="-0.0175 3.7525"/>
                  <!-- The wrist housing along the joint-6 axis: links 5 and 6's hulls reach
                       z6 = -0.13 and +0.056 m ([ROS] link5.stl, link6.stl). -->
                  <geom name="wrist_collision" class="collision" fromto="0 0 -0.07 0 0 0"/>
                  <geom name="wrist_visual" class="visual_dark" fromto="0 0 -0.07 0 0 0"/>

                  <!-- DH row 7 [FCI]: a = 0.088, d = 0, alpha = pi/2. -->
                  <body name="hand_link" pos="0.088 0 0" quat="1 1 0 0">
                    <!-- [GAZ] link 7: m = 7.35522e-01 kg; c = (1.0517e-02, -4.252e-03, 6.1597e-02) m;
                         I xx yy zz xy xz yz = 1.2516e-02 1.0027e-02 4.8150e-03 -4.2800e-04
                         -1.1960e-03 -7.4100e-04 kg m^2. No tool or hand mass is added: there is no
                         gripper, and the identified link-7 parameters are used as published. -->
                    <inertial pos="1.0517e-02 -4.252e-03 6.1597e-02" mass="7.35522e-01"
                              fullinertia="1.2516e-02 1.0027e-02 4.8150e-03 -4.2800e-04 -1.1960e-03 -7.4100e-04"/>
                    <!-- [FCI]: q7 in [-2.8973, 2.8973] rad. -->
                    <joint name="wrist_roll_joint" class="motor_1to10" range="-2.8973 2.8973"/>
                    <!-- Wrist and tool, on the joint-7 axis: from below joint 7 (link 6's hull
                         reaches z7 = -0.082 m) through the flange to the tool point. -->
                    <geom name="hand_collision" class="collision" fromto="0 0 -0.05 0 0 0.2104"/>
                    <geom name="hand_visual" class="visual" fromto="0 0 -0.05 0 0 0.2104"
                          rgba="0.8 0.2 0.1 1"/>
                    <!-- Flange [FCI]: a = 0, d = 0.107, alpha = 0, theta = 0. -->
                    <site name="flange_site" pos="0 0 0.107" size="0.005" group="4"/>
                    <!-- Tool point: flange + 0.1034 m along the flange z, the Franka Hand's TCP
                         ([ROS] franka_hand.xacro tcp_xyz; the hand sits on the flange with only a
                         -pi/4 turn about z, franka_robot.xacro): 0.107 + 0.1034 = 0.2104 m.
                         Its axes are the flange's (without the hand's -pi/4 turn). -->
                    <site name="ee_site" pos="0 0 0.2104" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_pan" joint="shoulder_pan_joint" class="motor_1to100"/>
    <motor name="shoulder_lift" joint="shoulder_lift_joint" class="motor_1to100"/>
    <motor name="upper_arm_roll" joint="upper_arm_roll_joint" class="motor_1to100"/>
    <motor name="elbow" joint="elbow_joint" class="motor_1to100"/>
    <motor name="forearm_roll" joint="forearm_roll_joint" class="motor_1to10"/>
    <motor name="wrist_pitch" joint="wrist_pitch_joint" class="motor_1to10"/>
    <motor name="wrist_roll" joint="wrist_roll_joint" class="motor_1to10"/>
  </actuator>

  <keyframe>
    <!-- Franka's ready pose q = (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4): the q_start that [ROS]'s
         franka_example_controllers/src/*_example_controller.cpp require; ctrl zeros. -->
    <key name="home" qpos="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"
         ctrl="0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
