<?xml version="1.0"?>
<!--
UR5e arm for flexdrake: primitive shapes only, no meshes, nothing from other packages.

Kinematics: Universal Robots' published standard DH parameters for the UR5e,
  d     = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996] m
  a     = [0, -0.425, -0.3922, 0, 0, 0] m
  alpha = [pi/2, 0, 0, pi/2, -pi/2, 0] rad
with T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) and theta_i = q_i (no joint offsets).
Since Rz and Tz commute, link i's frame is DH frame i-1 moved by Tz(d_i) and turned by Rz(q_i); so joint i's
origin in link i-1 is Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i), and each joint turns about its own z axis.
base_link is DH frame 0 and `flange` is DH frame 6 (it coincides with wrist_3_link's frame, because
a6 = alpha6 = 0), so X_base_flange(q) = T01 T12 T23 T34 T45 T56.

Dynamics: UR's published link masses and centres of mass. UR gives the centre of mass c_i of link i in DH
frame i; here it is expressed in link i's frame, i.e. Tx(a_i) Rx(alpha_i) c_i. UR does not publish UR5e
inertias, so each link's rotational inertia (about its centre of mass) is that of a solid cylinder of the link's
mass and roughly its size (radius r, length L, axis noted per link), which satisfies the triangle inequality.
Base mass (4.0 kg) is from UR's ur_description; it matters only if the base is not welded.

Joints: position limits +-2 pi (elbow +-pi), velocity limits 3.14 / 6.28 rad/s, effort limits 150 / 28 N m.
No damping, friction or rotor inertia. Each joint has a SimpleTransmission, so Drake's parser adds one actuator
per joint whose effort limit is the joint's <limit effort>.
-->
<robot name="ur5e" xmlns:drake="http://drake.mit.edu">
  <material name="ur_grey">
    <color rgba="0.70 0.72 0.75 1.0"/>
  </material>
  <material name="ur_blue">
    <color rgba="0.27 0.45 0.70 1.0"/>
  </material>
  <material name="ur_black">
    <color rgba="0.15 0.15 0.15 1.0"/>
  </material>

  <!-- DH frame 0. Weld this to the world (flexdrake.models.AddUr5e does). -->
  <link name="base_link">
    <!-- Solid cylinder r = 0.075, L = 0.09 about z. -->
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.008325" ixy="0" ixz="0" iyy="0.008325" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14" effort="150"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- Housing of joints 1 and 2; joint 2's axis is this frame's -y axis, through its origin. -->
  <link name="shoulder_link">
    <!-- UR centre of mass (0, -0.02561, 0.00193) in DH frame 1; solid cylinder r = 0.06, L = 0.14 about z. -->
    <inertial>
      <origin xyz="0 -0.00193 -0.02561" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.00952787" ixy="0" ixz="0" iyy="0.00952787" iyz="0" izz="0.0067698"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14" effort="150"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- Shoulder (origin) to elbow at (-0.425, 0, 0); the tube is offset 0.12 m along the joint axis (z). -->
  <link name="upper_arm_link">
    <!-- UR centre of mass (0.2125, 0, 0.11336) in DH frame 2; solid cylinder r = 0.054, L = 0.425 about x. -->
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.0117486" ixy="0" ixz="0" iyy="0.127164" iyz="0" izz="0.127164"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="-0.2125 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.425 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.2125 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.425 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.14" effort="150"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- Elbow (origin) to the wrist 1 axis at x = -0.3922. -->
  <link name="forearm_link">
    <!-- UR centre of mass (0.15, 0, 0.0265) in DH frame 3; solid cylinder r = 0.04, L = 0.3922 about x. -->
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.0022768" ixy="0" ixz="0" iyy="0.0376196" iyz="0" izz="0.0376196"/>
    </inertial>
    <visual>
      <origin xyz="-0.1961 0 0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.1961 0 0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="6.28" effort="28"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- Housing of joint 4 (z axis); joint 5's axis is this frame's -y axis, through (0, -0.0997, 0). -->
  <link name="wrist_1_link">
    <!-- UR centre of mass (0, -0.0018, 0.01634) in DH frame 4; solid cylinder r = 0.045, L = 0.12 about z. -->
    <inertial>
      <origin xyz="0 -0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.00233756" ixy="0" ixz="0" iyy="0.00233756" iyz="0" izz="0.00138713"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.13"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="6.28" effort="28"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- Housing of joint 5 (z axis); joint 6's axis is this frame's +y axis, through (0, 0.0996, 0). -->
  <link name="wrist_2_link">
    <!-- UR centre of mass (0, 0.0018, 0.01634) in DH frame 5; solid cylinder r = 0.045, L = 0.12 about z. -->
    <inertial>
      <origin xyz="0 0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.00221813" ixy="0" ixz="0" iyy="0.00221813" iyz="0" izz="0.00131625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0.0275 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.055"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.0275 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.055"/></geometry>
    </collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="6.28" effort="28"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- The tool flange disc; this frame's origin is the centre of the flange face, z out of the flange. -->
  <link name="wrist_3_link">
    <!-- UR centre of mass (0, 0, -0.001159) in DH frame 6; solid cylinder r = 0.032, L = 0.04 about z. -->
    <inertial>
      <origin xyz="0 0 -0.001159" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.000142107" ixy="0" ixz="0" iyy="0.000142107" iyz="0" izz="0.00018688"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.04"/></geometry>
      <material name="ur_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- DH frame 6 (T56's end): a massless frame where tools and the flexible link attach. -->
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>

  <transmission name="shoulder_pan_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_pan_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.67 kg·m²). -->
      <drake:rotor_inertia value="6.6e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="shoulder_lift_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_lift_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.67 kg·m²). -->
      <drake:rotor_inertia value="6.6e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="elbow_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.67 kg·m²). -->
      <drake:rotor_inertia value="6.6e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="wrist_1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_1_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.12 kg·m²). -->
      <drake:rotor_inertia value="1.2e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="wrist_2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_2_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.12 kg·m²). -->
      <drake:rotor_inertia value="1.2e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
  <transmission name="wrist_3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_3_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <!-- Harmonic drive 101:1; the rotor inertia reflects as gear_ratio² × rotor_inertia (0.12 kg·m²). -->
      <drake:rotor_inertia value="1.2e-05"/>
      <drake:gear_ratio value="101"/>
    </actuator>
  </transmission>
</robot>
