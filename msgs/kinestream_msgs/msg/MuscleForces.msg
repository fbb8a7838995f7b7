# Muscle recruitment at one instant: static optimisation (polynomial or
# min/max criterion) or MusIC, from the joint torques of that instant.
#
# header.stamp: the capture time of the kinematics and torque frame solved.
# frame_id: the model's ground frame.
std_msgs/Header header

# polynomial, minmax or music.
string method

# Muscle names, in the model's order. Length M.
string[] name
# Force along each tendon, N. Length M.
float64[] force
# Activation, 1 = the muscle's full capacity at this state. Length M.
float64[] activation
# Force at full activation at this state (the maximal isometric force, or
# with muscle physiology its rigid-tendon force-length-velocity capacity), N.
float64[] optimal_force

# Residual and reserve actuators (from the model's actuator file). Length K.
string[] actuator_name
# Their forces, N (point actuators) or N m (torque and coordinate actuators).
float64[] actuator_force

# Every coordinate of the model. Length N.
string[] coordinate_name
# Torque neither the muscles nor the actuators produced (beyond capacity, or a
# coordinate nothing acts on), N m or N. Zero on a solved frame.
float64[] overflow

# solved; overflow (beyond capacity: see overflow); invalid (a non-finite
# input, every output NaN); failed (the solver found no solution).
string status
# Solver iterations.
uint32 iterations
# Wall time of this frame's solution, moment arms included, s.
float64 solve_time
# Running counts since the node started: frames whose solution took longer
# than the time between input frames (not real time), and torque frames that
# were never solved (no kinematics of the same stamp arrived in time).
uint64 late_frames
uint64 dropped_frames
