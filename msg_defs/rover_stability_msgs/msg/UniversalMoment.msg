# The universal force and moment at the platform (thesis eqs 3.63, 3.70; Appendix F), the moment's
# decomposition into its parts (Figs 5.7-5.9, 5.14), and the platform attitude the model used.
# All vectors: in a gravity-aligned frame at the platform centre, REP 103 axes
# (x forward, y left, z up). header.frame_id names that frame.
# header.stamp: the stamp of the inputs (joint state) this was computed from.
# moment = moment_gravity + moment_inertial + moment_normal + moment_joint_torque.

std_msgs/Header header

# Three angles, not a rotation vector (front higher = negative pitch): from the IMU orientation
# (attitude_source imu: yaw 0, the frame turns with the heading) or computed from the joints and
# terrain (attitude_source kinematic: yaw from the wheel odometry; the loads do not depend on yaw).
geometry_msgs/Vector3 attitude  # rad: x roll, y pitch, z yaw (REP 103; R = Rx(roll) Ry(pitch) Rz(yaw)); the attitude the model used

# Universal force at the platform (N).
geometry_msgs/Vector3 force

# Universal moment at the platform (N*m).
geometry_msgs/Vector3 moment

# Parts of the universal moment (N*m): moments of the link weights, of the inertial forces and
# torques (sign per the dynamics convention), of the ground normal forces, and of the joint
# torques acting on the platform.
geometry_msgs/Vector3 moment_gravity
geometry_msgs/Vector3 moment_inertial
geometry_msgs/Vector3 moment_normal
geometry_msgs/Vector3 moment_joint_torque
