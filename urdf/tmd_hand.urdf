<?xml version="1.0"?>
<robot name="tmd_hand">
  <link name="palm">
    <inertial><origin xyz="0.0020000000000000018 -0.008 0.075" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.0042693333333333324" ixy="0" ixz="0" iyy="0.0039030000000000002" iyz="0" izz="0.004116333333333333"/></inertial>
    <visual><origin xyz="0.0020000000000000018 -0.008 0.075" rpy="0 0 0"/><geometry><box size="0.15 0.16399999999999998 0.156"/></geometry></visual>
    <collision><origin xyz="0.0020000000000000018 -0.008 0.075" rpy="0 0 0"/><geometry><box size="0.15 0.16399999999999998 0.156"/></geometry></collision>
  </link>
  <joint name="f1_j0" type="revolute">
    <parent link="palm"/><child link="f1_l0"/>
    <origin xyz="-0.00579 -0.06115 0.13262" rpy="0.1446 -1.4855 -2.4465"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="f1_l0">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="9.000000000000002e-06" ixy="0" ixz="0" iyy="9.000000000000002e-06" iyz="0" izz="9.000000000000002e-06"/></inertial>
  </link>
  <joint name="f1_j1" type="revolute">
    <parent link="f1_l0"/><child link="f1_l1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.3490658503988659" upper="1.5009831567151235" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="f1_l1">
    <inertial><origin xyz="0.0375 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="7.2000000000000005e-06" ixy="0" ixz="0" iyy="5.0475e-05" iyz="0" izz="5.0475e-05"/></inertial>
    <visual><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <visual><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <collision><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
    <collision><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="f1_j2" type="revolute">
    <parent link="f1_l1"/><child link="f1_l2"/>
    <origin xyz="0.075 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
  </joint>
  <link name="f1_l2">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="4.537499999999999e-06" ixy="0" ixz="0" iyy="1.2268749999999998e-05" iyz="0" izz="1.2268749999999998e-05"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
  </link>
  <joint name="f1_j3" type="revolute">
    <parent link="f1_l2"/><child link="f1_l3"/>
    <origin xyz="0.04 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
    <mimic joint="f1_j2" multiplier="1" offset="0"/>
  </joint>
  <link name="f1_l3">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.025"/><inertia ixx="2.4500000000000003e-06" ixy="0" ixz="0" iyy="4.558333333333334e-06" iyz="0" izz="4.558333333333334e-06"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
  </link>
  <joint name="f1_tip_joint" type="fixed">
    <parent link="f1_l3"/>
    <child link="f1_tip"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <link name="f1_tip"/>
  <joint name="f2_j0" type="revolute">
    <parent link="palm"/><child link="f2_l0"/>
    <origin xyz="-0.04815 -0.0121 0.1333" rpy="-0.3846 -1.3373 -2.7085"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="f2_l0">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="9.000000000000002e-06" ixy="0" ixz="0" iyy="9.000000000000002e-06" iyz="0" izz="9.000000000000002e-06"/></inertial>
  </link>
  <joint name="f2_j1" type="revolute">
    <parent link="f2_l0"/><child link="f2_l1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.3490658503988659" upper="1.5009831567151235" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="f2_l1">
    <inertial><origin xyz="0.0375 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="7.2000000000000005e-06" ixy="0" ixz="0" iyy="5.0475e-05" iyz="0" izz="5.0475e-05"/></inertial>
    <visual><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <visual><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <collision><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
    <collision><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="f2_j2" type="revolute">
    <parent link="f2_l1"/><child link="f2_l2"/>
    <origin xyz="0.075 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
  </joint>
  <link name="f2_l2">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="4.537499999999999e-06" ixy="0" ixz="0" iyy="1.2268749999999998e-05" iyz="0" izz="1.2268749999999998e-05"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
  </link>
  <joint name="f2_j3" type="revolute">
    <parent link="f2_l2"/><child link="f2_l3"/>
    <origin xyz="0.04 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
    <mimic joint="f2_j2" multiplier="1" offset="0"/>
  </joint>
  <link name="f2_l3">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.025"/><inertia ixx="2.4500000000000003e-06" ixy="0" ixz="0" iyy="4.558333333333334e-06" iyz="0" izz="4.558333333333334e-06"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
  </link>
  <joint name="f2_tip_joint" type="fixed">
    <parent link="f2_l3"/>
    <child link="f2_tip"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <link name="f2_tip"/>
  <joint name="f3_j0" type="revolute">
    <parent link="palm"/><child link="f3_l0"/>
    <origin xyz="-0.04598 0.02769 0.13884" rpy="-0.3846 -1.3373 -2.7085"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="f3_l0">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="9.000000000000002e-06" ixy="0" ixz="0" iyy="9.000000000000002e-06" iyz="0" izz="9.000000000000002e-06"/></inertial>
  </link>
  <joint name="f3_j1" type="revolute">
    <parent link="f3_l0"/><child link="f3_l1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.3490658503988659" upper="1.5009831567151235" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="f3_l1">
    <inertial><origin xyz="0.0375 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="7.2000000000000005e-06" ixy="0" ixz="0" iyy="5.0475e-05" iyz="0" izz="5.0475e-05"/></inertial>
    <visual><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <visual><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <collision><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
    <collision><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="f3_j2" type="revolute">
    <parent link="f3_l1"/><child link="f3_l2"/>
    <origin xyz="0.075 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
  </joint>
  <link name="f3_l2">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="4.537499999999999e-06" ixy="0" ixz="0" iyy="1.2268749999999998e-05" iyz="0" izz="1.2268749999999998e-05"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
  </link>
  <joint name="f3_j3" type="revolute">
    <parent link="f3_l2"/><child link="f3_l3"/>
    <origin xyz="0.04 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
    <mimic joint="f3_j2" multiplier="1" offset="0"/>
  </joint>
  <link name="f3_l3">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.025"/><inertia ixx="2.4500000000000003e-06" ixy="0" ixz="0" iyy="4.558333333333334e-06" iyz="0" izz="4.558333333333334e-06"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
  </link>
  <joint name="f3_tip_joint" type="fixed">
    <parent link="f3_l3"/>
    <child link="f3_tip"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <link name="f3_tip"/>
  <joint name="f4_j0" type="revolute">
    <parent link="palm"/><child link="f4_l0"/>
    <origin xyz="0.05226 0.02699 0.10262" rpy="0.547 -0.9824 -0.5784"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="f4_l0">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="9.000000000000002e-06" ixy="0" ixz="0" iyy="9.000000000000002e-06" iyz="0" izz="9.000000000000002e-06"/></inertial>
  </link>
  <joint name="f4_j1" type="revolute">
    <parent link="f4_l0"/><child link="f4_l1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.3490658503988659" upper="1.5009831567151235" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="f4_l1">
    <inertial><origin xyz="0.0375 0.0 0.0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="7.2000000000000005e-06" ixy="0" ixz="0" iyy="5.0475e-05" iyz="0" izz="5.0475e-05"/></inertial>
    <visual><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <visual><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></visual>
    <collision><origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.012" length="0.075"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
    <collision><origin xyz="0.075 0 0" rpy="0 0 0"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="f4_j2" type="revolute">
    <parent link="f4_l1"/><child link="f4_l2"/>
    <origin xyz="0.075 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
  </joint>
  <link name="f4_l2">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="4.537499999999999e-06" ixy="0" ixz="0" iyy="1.2268749999999998e-05" iyz="0" izz="1.2268749999999998e-05"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.011" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.011"/></geometry></collision>
  </link>
  <joint name="f4_j3" type="revolute">
    <parent link="f4_l2"/><child link="f4_l3"/>
    <origin xyz="0.04 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.17453292519943295" upper="1.8325957145940461" effort="1.2" velocity="3.0"/>
    <mimic joint="f4_j2" multiplier="1" offset="0"/>
  </joint>
  <link name="f4_l3">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="0.025"/><inertia ixx="2.4500000000000003e-06" ixy="0" ixz="0" iyy="4.558333333333334e-06" iyz="0" izz="4.558333333333334e-06"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></visual>
    <visual><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></visual>
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.014" length="0.04"/></geometry></collision>
    <collision><origin xyz="0.0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><sphere radius="0.014"/></geometry></collision>
  </link>
  <joint name="f4_tip_joint" type="fixed">
    <parent link="f4_l3"/>
    <child link="f4_tip"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <link name="f4_tip"/>
</robot>
