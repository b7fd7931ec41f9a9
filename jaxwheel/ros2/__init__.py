"""ROS 2 without a ROS installation: DDS through cyclonedds, ROS 2's names and wire format
(issue 22; docs/ros2.md).

API (import the submodules; this package imports nothing heavy)::

    from jaxwheel.ros2 import messages as m, qos, convert, validate
    from jaxwheel.ros2.node import Ros2Node
    from jaxwheel.ros2.topics import TOPICS, topic_spec

    node = Ros2Node(domain_id=0, interface=None, peers=())   # ROS_DOMAIN_ID; "lo", "eth0" or an IP
    spec = topic_spec("scan", "/front/scan")                 # type + QoS of a kind, renamed
    sub = node.subscriber(spec.name, spec.type, spec.reader_qos, on_message=fn)  # fn on DDS's thread
    sub = node.subscriber("/goal_pose", m.PoseStamped, qos.DEFAULT)   # no fn: poll
    sub.take() -> [msg, ...] (oldest first) ; sub.latest() -> newest or None ; sub.matched()
    sub.undecodable, sub.failed   # counts: samples that did not decode, handler exceptions
    pub = node.publisher("/map", m.OccupancyGrid, qos.LATCHED)
    pub.publish(msg) ; pub.matched()
    node.close()   # or `with Ros2Node(...) as node:`

messages (IDL structs, ROS field names and defaults; DDS type ``<pkg>::msg::dds_::<Type>_``):
    Time Duration Header Clock | Vector3 Point Quaternion Pose PoseStamped PoseArray
    PoseWithCovariance Twist TwistStamped TwistWithCovariance Transform TransformStamped |
    TFMessage | LaserScan PointField PointCloud2 | Odometry MapMetaData OccupancyGrid Path |
    KeyValue DiagnosticStatus DiagnosticArray; ``ROS_TYPES["sensor_msgs/msg/LaserScan"]``.
    PointCloud2.data and OccupancyGrid.data are ``bytes``.
qos: SENSOR_DATA (best effort, keep last 5), DEFAULT (reliable, 10), LATEST (reliable, 1: the
    /goal_pose reader), LATCHED (reliable, transient local, 1: /map, /tf_static), TF (reliable,
    100), CLOCK (best effort, 1);
    ``qos.profile(reliable, depth, transient_local)``.
topics: TOPICS[key] -> TopicSpec(name, type, writer_qos, reader_qos) for keys points, scan,
    odom, goal_pose, cmd_vel, map, plan, local_plan, via_points, tf, tf_static, diagnostics,
    clock; ``dds_topic_name("/scan") == "rt/scan"``.
convert: time_msg(s) / seconds(t) / header(s, frame); pose_msg(x, y, th) / pose_xytheta(pose);
    pose_stamped_msg / pose_stamped_xytheta; path_msg(poses (M,3), s, frame) / path_xytheta;
    pose_array_msg; twist_msg(v, w) / twist_v_omega; transform_stamped(parent, child, x, y, th,
    s, z=0); odometry_msg(pose, vel, s) / odometry_arrays; laser_scan_msg(...) /
    laser_scan_arrays(msg) -> (ranges, angles) / scan_message(msg, seq, stamp) -> ScanMessage;
    cloud_msg(points (N,3), s, frame) / cloud_points(msg) -> (N,3) float32;
    occupancy_grid_msg(maps.grid.OccupancyGrid, s, frame) / occupancy_grid(msg);
    diagnostic_status(name, level, message, {key: value}).
validate (None when usable, else a reason string): goal_problem(msg, map_frame="map",
    known_frames=()), cloud_problem(msg), scan_problem(msg).

Errors: bad domain ids, interfaces and topic names raise jaxwheel.errors.ConfigError.
"""
