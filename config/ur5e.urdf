<?xml version="1.0"?>
<!-- The UR5E for copycell, written from its standard DH table (see shared/kinematics):
     each joint's origin is the previous link's DH transform Tz(d)·Tx(a)·Rx(alpha), so the
     chain base -> tool0 equals DH forward kinematics (DH frame 0 is `base`, the world frame;
     `base_link` is `base` turned half a turn about z). Collision geometry is primitive shapes
     in each link's frame: spheres and capsules for the arm, a box for the gripper body. -->
<robot name="ur5e">
  <link name="base_link"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592654"/>
  </joint>
  <link name="base">
    <collision>
      <origin xyz="0 0 0.071250" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.142500"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.141592654"/>
  </joint>
  <link name="shoulder_link">
    <collision>
      <origin xyz="0 0 0.1625" rpy="0 0 0"/>
      <geometry><sphere radius="0.092"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.141592654"/>
  </joint>
  <link name="upper_arm_link">
    <collision>
      <origin xyz="-0.212500 0 0.138" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.110" length="0.367000"/></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592654" upper="3.141592654" effort="150" velocity="3.141592654"/>
  </joint>
  <link name="forearm_link">
    <collision>
      <origin xyz="-0.186976 0 0.015" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.098" length="0.327958"/></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.141592654"/>
  </joint>
  <link name="wrist_1_link">
    <collision>
      <origin xyz="0 0 0.1333" rpy="0 0 0"/>
      <geometry><sphere radius="0.066"/></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.141592654"/>
  </joint>
  <link name="wrist_2_link">
    <collision>
      <origin xyz="0 0 0.0997" rpy="0 0 0"/>
      <geometry><sphere radius="0.067"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.141592654"/>
  </joint>
  <link name="wrist_3_link">
    <collision>
      <origin xyz="0 0 0.079600" rpy="0 0 0"/>
      <geometry><sphere radius="0.044"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
  <!-- A parallel gripper (Robotiq 2F-85 sized) on the flange. Its fingers open and close,
       so motion models them from the [gripper] section of cell.toml; this is the body, 73 mm
       along the closing direction (tool y) and 83 mm across. The planner keeps [gripper]
       palm_m = 75 x 85 mm clear, 1 mm to spare on every side. -->
  <joint name="tool0-gripper" type="fixed">
    <parent link="tool0"/>
    <child link="gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper">
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><box size="0.083 0.073 0.11"/></geometry>
    </collision>
  </link>
</robot>
