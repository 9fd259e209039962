<?xml version="1.0"?>
<!--
  UR5e with a 6-axis force/torque sensor and a convex abdominal ultrasound probe.

  Kinematics are authored directly from Universal Robots' published DH table,
  "DH parameters for calculations of kinematics and dynamics" (Universal Robots
  support article, UR5e column):
      d     = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]   m
      a     = [0, -0.425, -0.3922, 0, 0, 0]             m
      alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]              rad
  (the UR5 value a3 = -0.39225 is NOT used).

  Frame layout: URDF link i (i = 1..6) = DH frame i-1 rotated by theta_i about
  its z axis. Hence joint 1 has an identity origin, joint i+1 has origin
  xyz = (a_i, 0, d_i), rpy = (alpha_i, 0, 0) and axis z, and the fixed joint
  to `flange` has origin (0, 0, d6), so `flange` = DH frame 6 and `base` =
  DH frame 0, the frame the UR controller reports TCP poses in.

  Joint limits: UR5e technical specifications give +-360 deg working range on
  every joint and 180 deg/s maximum speed on every joint; the elbow is limited
  to +-180 deg here, as in Universal Robots' ROS description (ur_description),
  because beyond that the forearm collides with the upper arm. Efforts are the
  rated joint torques of UR e-Series joint sizes (size 3: 150 N m for base,
  shoulder, elbow; size 1: 28 N m for the wrists), as in ur_description.

  Link masses and centres of mass are UR's published dynamics values for the
  UR5e (same UR support article): m = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365] kg,
  centres of mass (in DH frame i) [0,-0.02561,0.00193], [0.2125,0,0.11336],
  [0.15,0,0.0265], [0,-0.0018,0.01634], [0,0.0018,0.01634], [0,0,-0.001159] m,
  re-expressed below in the URDF link frames (p = (a_i,0,d_i) + Rx(alpha_i) c_i).
  UR does not publish inertia tensors there; the ones below are solid-cylinder
  approximations of each link (I = m(3r^2+L^2)/12 across, m r^2/2 along the axis)
  with the radii/lengths noted, so they are plausible, not measured.
-->
<robot name="ur5e_probe">

  <!-- DH frame 0. Mass 4.0 kg: not in UR's table; the value ur_description uses. -->
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="4.0"/>
      <!-- cylinder r = 0.075 m, L = 0.1 m, axis z -->
      <inertia ixx="0.008958" ixy="0" ixz="0" iyy="0.008958" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1"/></geometry>
    </collision>
  </link>

  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.00193 0.13689" rpy="0 0 0"/>
      <mass value="3.761"/>
      <!-- cylinder r = 0.06 m, L = 0.15 m, axis z -->
      <inertia ixx="0.010438" ixy="0" ixz="0" iyy="0.010438" iyz="0" izz="0.006770"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
    </collision>
  </link>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <!-- cylinder r = 0.054 m, L = 0.425 m, axis x -->
      <inertia ixx="0.011749" ixy="0" ixz="0" iyy="0.127163" iyz="0" izz="0.127163"/>
    </inertial>
    <visual>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </collision>
  </link>

  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <!-- cylinder r = 0.04 m, L = 0.3922 m, axis x -->
      <inertia ixx="0.002277" ixy="0" ixz="0" iyy="0.037579" iyz="0" izz="0.037579"/>
    </inertial>
    <visual>
      <origin xyz="-0.1961 0 0.0265" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.1961 0 0.0265" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </collision>
  </link>

  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.01634 0.1315" rpy="0 0 0"/>
      <mass value="1.37"/>
      <!-- cylinder r = 0.0375 m, L = 0.12 m, axis z -->
      <inertia ixx="0.002126" ixy="0" ixz="0" iyy="0.002126" iyz="0" izz="0.000963"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.12"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.12"/></geometry>
    </collision>
  </link>

  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.01634 0.0979" rpy="0 0 0"/>
      <mass value="1.3"/>
      <!-- cylinder r = 0.0375 m, L = 0.12 m, axis z -->
      <inertia ixx="0.002017" ixy="0" ixz="0" iyy="0.002017" iyz="0" izz="0.000914"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0997" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.12"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0997" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.12"/></geometry>
    </collision>
  </link>

  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.098441" rpy="0 0 0"/>
      <mass value="0.365"/>
      <!-- cylinder r = 0.0375 m, L = 0.0305 m, axis z -->
      <inertia ixx="0.000157" ixy="0" ixz="0" iyy="0.000157" iyz="0" izz="0.000257"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08435" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0305"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.08435" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0305"/></geometry>
    </collision>
  </link>

  <!-- DH frame 6: the tool flange face (ISO 9409-1-50-4-M6). -->
  <link name="flange"/>

  <!--
    Robotiq FT 300-S force/torque sensor: 75 mm diameter, 37.5 mm thick, 300 g
    (Robotiq FT 300-S instruction manual, mechanical specifications). The
    `ft_sensor` frame is on its tool-side measuring face, axes aligned with
    the flange; the sensor body lies between flange and this face.
  -->
  <link name="ft_sensor">
    <inertial>
      <origin xyz="0 0 -0.01875" rpy="0 0 0"/>
      <mass value="0.3"/>
      <!-- cylinder r = 0.0375 m, L = 0.0375 m, axis z -->
      <inertia ixx="0.000141" ixy="0" ixz="0" iyy="0.000141" iyz="0" izz="0.000211"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0375"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.01875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0375"/></geometry>
    </collision>
  </link>

  <!--
    Convex abdominal probe in its holder, 0.15 m from the sensor face to the
    transducer face: a 0.10 m cylindrical handle (r = 0.02 m) and a
    0.07 x 0.03 x 0.05 m head whose long side (x) is the array. Each piece is
    convex, so the collision shapes are usable directly by a physics engine.
    Mass 0.25 kg: typical of a convex probe plus a 3D-printed holder (assumed).
  -->
  <link name="probe_body">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="0.25"/>
      <!-- box 0.05 x 0.03 x 0.15 m -->
      <inertia ixx="0.000488" ixy="0" ixz="0" iyy="0.000521" iyz="0" izz="0.000071"/>
    </inertial>
    <visual name="handle">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.10"/></geometry>
    </visual>
    <visual name="head">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.07 0.03 0.05"/></geometry>
    </visual>
    <collision name="handle">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.10"/></geometry>
    </collision>
    <collision name="head">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.07 0.03 0.05"/></geometry>
    </collision>
  </link>

  <!-- Centre of the transducer face: +z along the beam, +x along the array. -->
  <link name="probe"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>

  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>

  <joint name="ft_sensor_joint" type="fixed">
    <parent link="flange"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.0375" rpy="0 0 0"/>
  </joint>

  <joint name="probe_mount_joint" type="fixed">
    <parent link="ft_sensor"/>
    <child link="probe_body"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="probe_face_joint" type="fixed">
    <parent link="probe_body"/>
    <child link="probe"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>

</robot>
