# All force plates over one point frame of the capture.
#
# header.stamp is the capture time of the first analog sub-sample of the
# frame (equal to the point frame's stamp for a C3D file); header.frame_id is
# the lab frame.

std_msgs/Header header

# Index of the point frame this block belongs to (0-based from the file's
# first frame); matches MarkerFrame.frame_index.
uint32 frame_index

# Analog (sub-sample) rate, Hz.
float64 sample_rate

# Number of sub-samples S carried by each plate in this frame.
uint32 samples

# Time of each sub-sample on the capture timeline, s (length S), when the
# samples are not on a uniform grid (an OpenSim table's rounded times); empty
# when sub-sample k is at k / sample_rate after the stamp (a C3D file).
float64[] sample_times

kinestream_msgs/ForcePlate[] plates
