# Generalized coordinates of a model at one instant, with their first and
# second time derivatives (what sensor_msgs/JointState cannot carry).
#
# header.stamp: the capture time these values are estimates for (a causal
# estimator's lag is already taken out: the stamp is that of the frame the
# derivatives are centred on). frame_id: the model's ground frame.
std_msgs/Header header

# Coordinate names, in the model's order. Length N.
string[] name

# rad for rotational coordinates, m for translational ones. Length N.
float64[] position
# rad/s or m/s. Length N.
float64[] velocity
# rad/s^2 or m/s^2. Length N.
float64[] acceleration

# False when the estimate is not to be trusted: some frame of the derivative
# window (inverse kinematics) did not converge, lost the markers of a
# coordinate (held), or fits its markers far worse than the trial so far; or
# the input had NaN. Downstream nodes publish such a frame as unknown (NaN
# torques, muscle forces with status invalid), never as if it were good.
bool valid

# Root-mean-square marker residual of the inverse kinematics fit, m (NaN when
# the coordinates did not come from markers).
float64 marker_rms
