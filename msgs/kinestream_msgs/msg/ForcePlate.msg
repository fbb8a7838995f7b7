# One force plate over one point frame: every analog sub-sample of the frame.
#
# All vectors are in the lab frame, interleaved x, y, z per sub-sample, so a
# field of S sub-samples has length 3 S, sub-sample k at k / sample_rate
# after the stamp of the enclosing ForcePlateFrame.

# Plate name ("1", "2", ... for a C3D file; the force identifier of a .mot file;
# the ExternalForce's name when an ExternalLoads file chose the columns, and
# then force, center_of_pressure and free_moment are its force, point and
# torque, expressed in the frames that file names: ground unless it says
# otherwise; moment is NaN then, and when the force names no point).
string name

# C3D FORCE_PLATFORM:TYPE (1 to 4); 0 for a plate read from an OpenSim .mot
# file, which carries no plate geometry.
uint8 type

# Ground reaction force: force of the plate on the subject, N.
float64[] force

# Moment of that force about the plate's reference point (the centre of its
# surface, the mean of its corners; the lab origin for type 0), N m.
float64[] moment

# Centre of pressure on the plate surface, m. NaN where the plate is unloaded
# (see cop_valid).
float64[] center_of_pressure

# Free moment about the centre of pressure, N m (only the component normal
# to the plate is non-zero). NaN where cop_valid is false.
float64[] free_moment

# true where the normal force exceeds the loading threshold, so that the
# centre of pressure and the free moment are defined. Length S.
bool[] cop_valid

# Plate surface corners in the lab frame, m, interleaved x, y, z, 4 corners
# in FORCE_PLATFORM:CORNERS order. Empty for type 0.
float64[] corners
