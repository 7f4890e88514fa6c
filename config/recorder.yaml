# recorder node (rov_dp/recorder_node.py) parameters. The topic list defaults to every topic of DESIGN.md
# section 3 (plus sensors/sync and the controller diagnostics); /rosout is recorded as well.
/**:
  ros__parameters:
    mode: "lockstep"                  # selects the QoS the recorder subscribes with (the publishers' QoS)
    output: ""                        # bag directory (must not exist); "" = ./rov_dp_<date>_<time>
    storage: "mcap"                   # rosbag2 default since Iron; "sqlite3" on request
    record_rosout: true
    chunk_size: 32768                 # [bytes] MCAP chunk written + flushed at this size: a SIGKILL loses < 1 s
