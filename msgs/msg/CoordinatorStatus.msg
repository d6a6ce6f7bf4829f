# Coordinator status, published on /crossway/status once per cycle, also while no vehicle
# is present (then vehicles is 0, controller empty, the times NaN): a heartbeat.
# header.frame_id is "intersection".
std_msgs/Header header
# Coordinator cycle number.
uint64 cycle
# Number of vehicles commanded this cycle.
uint32 vehicles
# Controller that decided this cycle: policy, vics, fcfs or brake.
string controller
# Why the policy did not decide (empty when the policy decided).
string fallback_reason
# Policy compute time [s]; NaN when the policy did not run.
float64 policy_compute_s
# VICS compute time [s]; NaN when VICS did not run.
float64 vics_compute_s
# From receipt of the newest state used to the last command published [s].
float64 cycle_latency_s
# Cumulative number of cycles whose commands missed the deadline.
uint32 deadline_misses
# Cumulative number of rejected input messages.
uint32 rejected_inputs
# Commands of this cycle the output clamp changed into [-5, 5] m/s^2 (0 in cycles without
# vehicles). Appended last: the fields above keep their layout.
uint32 clamped_commands
# The safety supervisor (docs/supervisor.md). Appended after clamped_commands: a status
# written before them decodes with the counts 0, the time NaN and no ids.
# Vehicles the supervisor checked this cycle: `vehicles` while it runs, 0 when the
# coordinator runs with --no-supervisor (and in cycles without vehicles).
uint32 supervised_vehicles
# Commands of this cycle the supervisor replaced (before the output clamp).
uint32 supervisor_replaced
# Of those, vehicles already outside the supervisor's safe set (told to brake).
uint32 supervisor_unsafe
# Supervisor compute time this cycle [s]; NaN when it did not run.
float64 supervisor_compute_s
# Ids of the vehicles whose commands the supervisor replaced this cycle, comma-separated
# (ids are ROS 2 name tokens, without commas); empty when none.
string supervisor_replaced_ids
