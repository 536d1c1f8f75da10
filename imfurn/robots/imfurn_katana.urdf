<?xml version="1.0"?>
<!--
  imfurn_katana: the robot bundled with imfurn, in the spirit of the source paper's robot
  (a Katana-like 6-joint arm with a parallel gripper on a Yamabico-size differential-drive
  base, a camera on a mast and a tilting 2D laser scanner on the base front).

  Primitive geometry only (boxes and cylinders). SI units. Conventions:
  * base_link is the root, at floor level, under the midpoint of the wheel axle;
    x forward, y left, z up.
  * At zero joint angles the arm stands straight up; arm_joint_2/3/5 pitch about y
    (positive = lean forward), arm_joint_1/4/6 turn about the link's z axis.
  * hand: grasp point between the fingertips; z = approach direction (out of the gripper),
    x = finger closing direction. Finger opening = finger_1_joint + finger_2_joint.
  * camera: optical frame (x right, y down, z along the optical axis), on the mast at
    1.10 m, looking forward and 20 degrees down.
  * laser: scan frame of the 2D scanner (x forward, z up, scan plane = xy) at 0.40 m;
    it tilts about its y axis (laser_tilt_joint).
-->
<robot name="imfurn_katana">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <material name="white"><color rgba="0.95 0.95 0.95 1"/></material>
  <!-- mobile base body, Yamabico-size; origin on the floor -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="25"/>
      <inertia ixx="0.520833" ixy="0" ixz="0" iyy="0.609375" iyz="0" izz="0.755208"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.45 0.4 0.3"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.45 0.4 0.3"/></geometry>
    </collision>
  </link>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00035" ixy="0" ixz="0" iyy="0.00035" iyz="0" izz="0.000625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.22 0.05" rpy="0 0 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00035" ixy="0" ixz="0" iyy="0.00035" iyz="0" izz="0.000625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.22 0.05" rpy="0 0 0"/>
  </joint>
  <link name="laser_mount_link">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.33333e-05" ixy="0" ixz="0" iyy="3.33333e-05" iyz="0" izz="6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.02"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.02"/></geometry>
    </collision>
  </link>
  <joint name="laser_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="laser_mount_link"/>
    <origin xyz="0.17 0 0.35" rpy="0 0 0"/>
  </joint>
  <!-- 2D laser scanner (URG-04LX-like); this link's frame is the scan frame -->
  <link name="laser">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.16"/>
      <inertia ixx="9.03333e-05" ixy="0" ixz="0" iyy="9.03333e-05" iyz="0" izz="5e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.07"/></geometry>
    </collision>
  </link>
  <joint name="laser_tilt_joint" type="revolute">
    <parent link="laser_mount_link"/>
    <child link="laser"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.9" effort="2" velocity="1"/>
  </joint>
  <link name="mast_link">
    <inertial>
      <origin xyz="0 0 0.385" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.0994167" ixy="0" ixz="0" iyy="0.0994167" iyz="0" izz="0.0012"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.385" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.77"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.385" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.77"/></geometry>
    </collision>
  </link>
  <joint name="mast_joint" type="fixed">
    <parent link="base_link"/>
    <child link="mast_link"/>
    <origin xyz="-0.12 0 0.35" rpy="0 0 0"/>
  </joint>
  <!-- camera body: x forward (optical axis), y left, z up -->
  <link name="camera_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="6.66667e-05" ixy="0" ixz="0" iyy="2.08333e-05" iyz="0" izz="6.08333e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.08 0.04"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.08 0.04"/></geometry>
    </collision>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="mast_link"/>
    <child link="camera_link"/>
    <origin xyz="0.045 0 0.75" rpy="0 0.35 0"/>
  </joint>
  <!-- camera optical frame: x right, y down, z forward -->
  <link name="camera">
  </link>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 -1.570796327"/>
  </joint>
  <link name="pedestal_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0068" ixy="0" ixz="0" iyy="0.0068" iyz="0" izz="0.0036"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.2"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.2"/></geometry>
    </collision>
  </link>
  <joint name="pedestal_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pedestal_link"/>
    <origin xyz="0.1 0 0.35" rpy="0 0 0"/>
  </joint>
  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.0049075" ixy="0" ixz="0" iyy="0.0049075" iyz="0" izz="0.001815"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="pedestal_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1.5"/>
  </joint>
  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00693333" ixy="0" ixz="0" iyy="0.00693333" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.28"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.28"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="2.35" effort="10" velocity="1.5"/>
  </joint>
  <link name="arm_link_3">
    <inertial>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.001095" ixy="0" ixz="0" iyy="0.001095" iyz="0" izz="0.0003675"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.135"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.135"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.28" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/>
  </joint>
  <link name="arm_link_4">
    <inertial>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0009125" ixy="0" ixz="0" iyy="0.0009125" iyz="0" izz="0.00030625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.135"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.135"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_4" type="revolute">
    <parent link="arm_link_3"/>
    <child link="arm_link_4"/>
    <origin xyz="0 0 0.135" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1.5"/>
  </joint>
  <link name="arm_link_5">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001575" ixy="0" ixz="0" iyy="0.0001575" iyz="0" izz="0.000135"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_5" type="revolute">
    <parent link="arm_link_4"/>
    <child link="arm_link_5"/>
    <origin xyz="0 0 0.135" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <!-- gripper palm; fingers slide along x -->
  <link name="gripper_link">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="9.91667e-05" ixy="0" ixz="0" iyy="0.0002625" iyz="0" izz="0.000309167"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.09 0.05 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.09 0.05 0.03"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_6" type="revolute">
    <parent link="arm_link_5"/>
    <child link="gripper_link"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1.5"/>
  </joint>
  <link name="finger_1_link">
    <inertial>
      <origin xyz="0.006 0 0.03" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.875e-05" ixy="0" ixz="0" iyy="1.56e-05" iyz="0" izz="4.35e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.006 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.006 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="finger_1_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.045" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_2_link">
    <inertial>
      <origin xyz="-0.006 0 0.03" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.875e-05" ixy="0" ixz="0" iyy="1.56e-05" iyz="0" izz="4.35e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.006 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.006 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="finger_2_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.045" effort="20" velocity="0.1"/>
  </joint>
  <!-- grasp point between the fingertips: z approach, x closing direction -->
  <link name="hand">
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="gripper_link"/>
    <child link="hand"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
  </joint>
</robot>
