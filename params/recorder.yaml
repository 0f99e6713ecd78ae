# recorder: the suite's topics into a rosbag2 bag (MCAP storage + metadata.yaml), off the
# control path (docs/recording.md). `l04 bag info|play|repair DIR` reads what it writes.
recorder:
  ros__parameters:
    topics: ["*"]              # names or glob patterns (`*` any characters, `?` one, `[ab]`, `{a,b}`): ["/hw/*", "/joint_states"]; "*" = every suite topic, and with `discover` every other
    exclude: []                # names or patterns left out, e.g. ["/sim/*"]
    discover: true             # also record topics discovered on the graph that match `topics` (types from discovery, must be known to l04_msgs)
    output: ""                 # bag directory; "" = rosbag2_YYYY_MM_DD-HH_MM_SS (local time) in the working directory; `recorder -o DIR` overrides
    compression: none          # none | zstd | lz4 (MCAP chunk compression, as `ros2 bag record -s mcap` with a storage preset)
    compression_level: 0       # 0 = the codec's default
    chunk_size_bytes: 786432   # uncompressed bytes per chunk (the MCAP default): at most this is lost to a SIGKILL
    max_bag_size_bytes: 0      # split to a new .mcap file at this size (0 = never), like --max-bag-size
    max_bag_duration_s: 0.0    # split after this long (0 = never), like --max-bag-duration
    flush_interval_s: 1.0      # finish the open chunk at least this often (0 = only when full): bounds a kill's loss in time too
    queue_capacity: 100000     # messages between the DDS readers and the writer thread (~10 s of every 1 kHz topic): a full queue drops and counts
    reader_depth: 1000         # keep-last depth of each DDS subscription (1 s of a 1 kHz topic while the reader thread is busy)
    discovery_period_s: 0.2    # how often discovered publishers are looked at
    diagnostics_period_s: 1.0  # /diagnostics "recorder: bag" with the counts (0 = never)
