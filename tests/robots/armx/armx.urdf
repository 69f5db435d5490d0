<?xml version="1.0"?>
<!-- A third arm the shipped tables never contained (tests/robots/README.md): six joints in a
     z-x-x-z-x-z layout whose pitch joints sit in frames turned about z, so axes, offsets and
     limits all differ from arm7 and arm6. Written by hand for the bring-your-own-robot tests. -->
<robot name="armx">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.08" length="0.1"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" velocity="1.6" effort="150"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 0.125"/><mass value="5.772677"/><inertia ixx="0.03713755" ixy="0" ixz="0" iyy="0.03713755" iyz="0" izz="0.01414306"/></inertial>
    <collision><origin xyz="0 0 0.125"/><geometry><cylinder radius="0.07" length="0.25"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.25" rpy="0 0 1.570796327"/><axis xyz="1 0 0"/>
    <limit lower="-1.9" upper="2.2" velocity="1.4" effort="150"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 0.2"/><mass value="6.785840"/><inertia ixx="0.09658512" ixy="0" ixz="0" iyy="0.09658512" iyz="0" izz="0.01221451"/></inertial>
    <collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.06" length="0.4"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="2.6" velocity="1.8" effort="100"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0 0 0.1"/><mass value="2.356194"/><inertia ixx="0.00932660" ixy="0" ixz="0" iyy="0.00932660" iyz="0" izz="0.00294524"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" velocity="2.4" effort="40"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0 0 0.075"/><mass value="1.431388"/><inertia ixx="0.00340849" ixy="0" ixz="0" iyy="0.00340849" iyz="0" izz="0.00144928"/></inertial>
    <collision><origin xyz="0 0 0.075"/><geometry><cylinder radius="0.045" length="0.15"/></geometry></collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.15" rpy="0 0 -1.570796327"/><axis xyz="1 0 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.4" effort="40"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0 0 0.04"/><mass value="0.603186"/><inertia ixx="0.00056297" ixy="0" ixz="0" iyy="0.00056297" iyz="0" izz="0.00048255"/></inertial>
    <collision><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.04" length="0.08"/></geometry></collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="3.0" effort="20"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0 0 0.01"/><mass value="0.150796"/><inertia ixx="0.00006535" ixy="0" ixz="0" iyy="0.00006535" iyz="0" izz="0.00012064"/></inertial>
    <collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.04" length="0.02"/></geometry></collision>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="link6"/><child link="hand"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.6"/><inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0015"/></inertial>
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.06 0.16 0.04"/></geometry></collision>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="hand"/><child link="finger_left"/>
    <origin xyz="0 0 0.04"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="40"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0 0.006 0.025"/><mass value="0.05"/><inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.000005"/></inertial>
    <collision><origin xyz="0 0.006 0.025"/><geometry><box size="0.02 0.012 0.05"/></geometry></collision>
  </link>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="hand"/><child link="finger_right"/>
    <origin xyz="0 0 0.04"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="40"/>
    <mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="0 -0.006 0.025"/><mass value="0.05"/><inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.000005"/></inertial>
    <collision><origin xyz="0 -0.006 0.025"/><geometry><box size="0.02 0.012 0.05"/></geometry></collision>
  </link>
  <joint name="tcp_joint" type="fixed">
    <parent link="hand"/><child link="tcp"/>
    <origin xyz="0 0 0.075"/>
  </joint>
  <link name="tcp"/>
</robot>
