# One event of a capture (a C3D file's EVENT group, else its header's events),
# published by the replay with the first point frame at or after its time.
#
# header.stamp is the event's time on the capture's own timeline (the same
# timeline as the frames: a C3D time of t s is t s from the acquisition's
# first frame); header.frame_id is the lab frame.

std_msgs/Header header

# What happened, as the file names it ("Foot Strike", "RHS", ...).
string label

# Its context ("Left", "Right", "General", ...); empty when the file gives none.
string context

# Free text of the file about the event; empty when it gives none.
string description

# The subject the event belongs to; empty when the file names none.
string subject
