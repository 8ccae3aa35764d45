# Parameters of the style_recognizer node (hev_style_recognizer/node.py), a ROS 2 params file:
#   style_recognizer --ros-args --params-file config/style_recognizer.yaml [-p name:=value ...]
# The node turns the 50 Hz pedal/accel/odom topics into one style level per period (paper Eq. 24-25, Table II).
/**:
  ros__parameters:
    # Style model JSON written by hev-style-train; '' = the shipped config/style_model.json (found through
    # hev_powertrain.paths.config_path: HEV_CONFIG_DIR, the repo config/, or the installed share/ config).
    model_file: ''
    # Update period T [s] of Eq. 25: the level of the mean of the last T seconds of samples. The paper uses 1 s.
    period_s: 1.0
    # A period whose mean speed is below this [m/s] is idle and gets level 0 (Eq. 25 note). 0.5 m/s = 1.8 km/h,
    # below walking pace: wheel-speed noise at a stop gives no style level, and the bus never cruises this slowly.
    idle_speed_mps: 0.5
    # Comma-separated feature list; '' = the model's own (a list must equal the model's features, in order).
    # The shipped model uses throttle,accel,log_pedal_rate: 97.6 % moderate / 86.6 % aggressive seconds on the five
    # held-out drivers; the paper's throttle,accel alone give 97.3 / 82.4 % (why: hev_experiments/style_tools.py
    # docstring and README). A model trained with --features throttle,accel runs with this node unchanged.
    features: ''
    # 'stamp': period boundaries from the message stamps (simulation time; deterministic in lockstep, default).
    # 'wall': the system clock closes periods (a timer at T/10) and a sample belongs to the period it is received in.
    time_source: stamp
    # The plant's step [s] (its dt, 50 Hz): samples are joined only on this grid and in step order, so a forged or
    # future-stamped sample can neither move the join forward nor evict the live sample (issue 14).
    dt: 0.02
    # Nodes that must be matched on this node's outputs before it publishes (estimates are held back until
    # then), e.g. "ecms_controller,hev_bag_record"; '' = publish at once.
    wait_for_nodes: ''
