"""Named QoS profiles, in one place for every node.

- LATCHED: maps, plans and paths. Reliable, transient local, depth 1: a late subscriber still
  gets the last message.
- COMMAND: velocity commands and requests. Reliable, volatile, small depth.
- STATE: odometry, tracks, predictions, status. Reliable, volatile, depth 10.
- SENSOR: high-rate data where loss is fine (best effort, depth 5). Subscribers that accept
  either kind of publisher should use SENSOR (best effort matches reliable publishers).
- CLOCK: /clock as rosgraph expects it (best effort is what rclpy's time source subscribes with).
- VIEW: what viewers display (markers, the UAV pose). Reliable, volatile, depth 2: RViz and
  Foxglove subscribe reliable by default, and a reliable reader matches only a reliable writer.
- TF / TF_STATIC: /tf and /tf_static as tf2 uses them (reliable, depth 100; static: reliable,
  transient local, depth 1, so a late listener gets the fixed frames).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
# rclpy (Jazzy) has no qos_profile_clock: this is what rclpy's TimeSource subscribes with
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)
VIEW = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE)
TF_STATIC = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
