# Parameters of the stability_monitor node (rover_stability.ros.node).
#   .venv/bin/stability_monitor --ros-args --params-file config/stability_monitor.yaml
# Every parameter is listed with its default (docs/reference.md, Parameters). Doubles must be written with
# a decimal point (1.0, not 1): ROS 2 refuses an integer for a double parameter.
stability_monitor:
  ros__parameters:
    # lifecycle: configure + activate at start (false: wait for a lifecycle manager)
    autostart: true
    # inputs
    joint_states_topic: /joint_states
    imu_topic: /imu/data
    terrain_topic: /terrain
    grid_map_topic: /elevation_map   # grid_map_msgs/GridMap (terrain_source grid_map | auto)
    grid_map_layer: elevation        # its elevation layer (m); normal_x/y/z layers give the slopes
    odom_topic: /odom                # nav_msgs/Odometry: base_link's pose in the map's frame
    input_reliability: best_effort   # best_effort (sensor-data QoS) | reliable (replay)
    input_depth: 5
    # outputs (/stability/*, RELIABLE; /stability/margin also TRANSIENT_LOCAL depth 1)
    output_depth: 10
    frame_id: base_stabilized        # gravity-aligned, at the platform centre, turned with its heading
    diagnostics_period: 1.0          # s
    loss_warn_fraction: 0.01         # inputs status WARN while an input loses more than this fraction
    executor: events                 # events (rclpy's EventsExecutor) | single_threaded
    warning_throttle: 2.0            # s, per kind of bad input
    # cycle trigger and synchronisation
    cycle_mode: on_joint_state       # on_joint_state | timer
    cycle_rate_hz: 50.0              # timer mode only
    sync_policy: latest              # latest (live) | stamp (replay: results independent of arrival order)
    sync_timeout: 0.1                # s of wall time a joint state may wait under sync_policy stamp
    # rover: parameter file ("" = the installed config/rover.yaml) and a gravity override (0 = the file's)
    rover_config: ""
    gravity: 0.0
    # names of the 12 joints in sensor_msgs/JointState, in the order differential_r, differential_l,
    # conjunctional_r, conjunctional_l, shoulder_rf, shoulder_rr, shoulder_lf, shoulder_lr,
    # wheel_rf, wheel_rr, wheel_lf, wheel_lr
    joint_names: [differential_r, differential_l, conjunctional_r, conjunctional_l,
                  shoulder_rf, shoulder_rr, shoulder_lf, shoulder_lr,
                  wheel_rf, wheel_rr, wheel_lf, wheel_lr]
    # model inputs
    attitude_source: imu             # imu | kinematic (from joints + terrain)
    acceleration_source: imu         # imu | wheels (front wheels' a4 theta4'')
    convention: physical             # physical | thesis
    model_backend: auto              # auto | numba (compiled kernel) | numpy (reference; no numba loaded)
    imu_timeout: 0.2                 # s, max age of the IMU sample behind the joint-state stamp
    terrain_timeout: 1.0             # s
    joint_timeout: 0.2               # s, timer mode: max age of the joint state behind the cycle time
    quaternion_tolerance: 0.001      # accepted | |q| - 1 |
    joint_accel_time_constant: 0.02  # s, low-pass of the joint accelerations (0 = raw difference)
    max_stamp_gap: 0.5               # s, a larger gap restarts the acceleration estimators
    time_jump_tolerance: 1.0         # s, a stamp this far behind the newest is a jump back: state cleared
    # alarm levels on the minimum margin per weight (m)
    level_warn: 0.05
    level_alarm: 0.02
    level_hysteresis: 0.005
    level_min_duration: 0.5          # s
    level_reached_tolerance: 1.0e-09
    # what drives the level and time_to_tip: thesis | dynamic_margin | static_margin | energy_margin
    # (m, the level_* thresholds above) | force_angle (Force-Angle minimum / weight, rad: the level_*
    # thresholds are then read in rad); docs/guide/monitor.md "Peer criteria and time to tip"
    criterion: thesis
    # time to tip (criteria.TimeToTip): least-squares fit of the driving value over a sliding window
    time_to_tip_window: 2.0          # s
    time_to_tip_order: 1             # 1 linear | 2 quadratic
    time_to_tip_warn: 0.0            # s, WARN early below this predicted time to tip (0 = off; e.g. 3.0)
    # wheel contact from geometry: a wheel more than this above its ground at the cycle's attitude
    # is off the ground (no load, not in the support polygon; /diagnostics "lifted wheels")
    contact_height_tolerance: 0.02   # m
    # /stability/markers (visualization_msgs/MarkerArray, RViz2/Foxglove) of the newest cycle
    markers_rate_hz: 10.0            # Hz, on a timer off the fast cycle; 0 = not published
    sensitivity_rate_hz: 10.0        # Hz, /stability/margin_sensitivity of the newest known cycle; 0 = off
    # Trust (docs/reliability.md): key file (chmod 600) of the HMAC-SHA256 auth_code on the margin
    # and acceleration limits, the same on stability_supervisor; "" = unsigned (a startup warning)
    auth_key_file: ""
    liveliness_lease: 0.5            # s, AUTOMATIC liveliness of the margin publisher; 0 = none
    # A real stack's inputs (docs/guide/monitor.md, docs/guide/terrain.md):
    # where the ground comes from: auto (the terrain topic while it is fresh, else a fresh elevation
    # map, else the support plane through the wheel contacts from the joints and the IMU attitude)
    # | topic | support_plane | grid_map
    terrain_source: auto
    # pose of the IMU frame in base_link, as a URDF joint origin (write doubles with a decimal point)
    imu_mounting_xyz: [0.0, 0.0, 0.0]      # m
    imu_mounting_rpy: [0.0, 0.0, 0.0]      # rad, R = Rz(yaw) Ry(pitch) Rx(roll)
    acceleration_envelope: true      # publish /stability/acceleration_limits (the supervisor's LIMIT); false: NaN limits
