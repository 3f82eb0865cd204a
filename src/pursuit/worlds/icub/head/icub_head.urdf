<?xml version='1.0' encoding='utf-8'?>
<robot name="iCub">
  <link name="head">
    <inertial>
      <origin xyz="-0.000574157809265 0.113511 -0.0075392" rpy="0 0 0" />
      <mass value="1.50691" />
      <inertia ixx="0.00680478" ixy="-1.60267e-05" ixz="7.28166e-05" iyy="0.00634736" iyz="0.000292091" izz="0.00478116" />
    </inertial>
    <visual>
      <origin xyz="0 -0.067153 -0.0295008" rpy="0 0 0" />
      <geometry>
        <mesh filename="sim_sea_2-5_head_prt-binary.obj" scale="0.001 0.001 0.001" />
      </geometry>
      <material name="head_color">
        <color rgba="1 1 1 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 -0.067153 -0.0295008" rpy="0 0 0" />
      <geometry>
        <mesh filename="sim_sea_2-5_head_prt-binary.obj" scale="0.001 0.001 0.001" />
      </geometry>
    </collision>
  </link>
  <link name="eyes_tilt_frame">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.001" />
      <inertia ixx="0.001" ixy="0.0" ixz="0.0" iyy="0.001" iyz="0.0" izz="0.001" />
    </inertial>
  </link>
  <joint name="eyes_tilt" type="revolute">
    <origin xyz="1.90392435799427e-10 0.104896999999692 0.0455907000018309" rpy="-2.35618706953753 1.57079632678797 0.785405584052268" />
    <axis xyz="0.0 0.0 1.0" />
    <parent link="head" />
    <child link="eyes_tilt_frame" />
    <limit effort="50000" lower="-0.5235987755982988" upper="0.5235987755982988" velocity="50000" />
  </joint>
  <link name="l_eye">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.01" />
      <inertia ixx="0.001" ixy="0.0" ixz="0.0" iyy="0.001" iyz="0.0" izz="0.001" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.01" rpy="0.0 0.0 0.0" />
      <geometry>
        <mesh filename="l_eye.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="l_eye_color">
        <color rgba="1.0 1.0 1.0 1" />
      </material>
    </visual>
  </link>
  <link name="l_eye_pupil">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.03" rpy="0 0 0" />
      <geometry>
        <mesh filename="l_eye_pupil.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="l_eye_pupil_color">
        <color rgba="0.1 0.1 0.1 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.03" rpy="0 0 0" />
      <geometry>
        <mesh filename="l_eye_pupil.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="l_eye_pupil_color">
        <color rgba="0.1 0.1 0.1 1" />
      </material>
    </collision>
  </link>
  <joint name="l_eye_pan_joint" type="revolute">
    <origin xyz="0.0 0.0 -0.034" rpy="0.0 -1.5707963267949 0.0" />
    <axis xyz="0.0 1.0 0.0" />
    <parent link="eyes_tilt_frame" />
    <child link="l_eye" />
    <limit effort="50000" lower="-0.5235987755982988" upper="0.9599310885968813" velocity="50000" />
  </joint>
  <joint name="l_eye_pupil_joint" type="fixed">
    <parent link="l_eye" />
    <child link="l_eye_pupil" />
  </joint>
  <link name="r_eye">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.01" />
      <inertia ixx="0.001" ixy="0.0" ixz="0.0" iyy="0.001" iyz="0.0" izz="0.001" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.01" rpy="0.0 0.0 0.0" />
      <geometry>
        <mesh filename="r_eye.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="r_eye_color">
        <color rgba="1.0 1.0 1.0 1" />
      </material>
    </visual>
  </link>
  <link name="r_eye_pupil">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.03" rpy="0 0 0" />
      <geometry>
        <mesh filename="r_eye_pupil.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="r_eye_pupil_color">
        <color rgba="0.1 0.1 0.1 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.03" rpy="0 0 0" />
      <geometry>
        <mesh filename="r_eye_pupil.obj" scale="1.0 1.0 1.0" />
      </geometry>
      <material name="r_eye_pupil_color">
        <color rgba="0.1 0.1 0.1 1" />
      </material>
    </collision>
  </link>
  <joint name="r_eye_pan_joint" type="revolute">
    <origin xyz="0.0 0.0 0.034" rpy="0.0 -1.5707963267949 0.0" />
    <axis xyz="0.0 1.0 0.0" />
    <parent link="eyes_tilt_frame" />
    <child link="r_eye" />
    <limit effort="50000" lower="-0.9599310885968813" upper="0.5235987755982988" velocity="50000" />
  </joint>
  <joint name="r_eye_pupil_joint" type="fixed">
    <parent link="r_eye" />
    <child link="r_eye_pupil" />
  </joint>
</robot>