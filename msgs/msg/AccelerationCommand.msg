# Acceleration command, published by the coordinator on /crossway/vehicle/<id>/accel_cmd.
# header.stamp is the time of publication; header.frame_id is "intersection".
std_msgs/Header header
# Vehicle the command is for.
string vehicle_id
# Commanded longitudinal acceleration [m/s^2], held until the next command.
# Always finite and within [-5, 5]: the coordinator clamps every command at its output.
float64 acceleration
# Stamp of the vehicle state the command was computed from.
builtin_interfaces/Time state_stamp
# Coordinator cycle number.
uint64 cycle
# Controller that produced the command: policy, vics, fcfs or brake.
string source
