# State of a replay node, published when it changes and once per second.

uint8 STOPPED = 0
uint8 PLAYING = 1
uint8 PAUSED = 2
uint8 FINISHED = 3

# header.stamp is the capture time of the last frame published.
std_msgs/Header header

# File being replayed.
string source

uint8 state

# Frame window being replayed (0-based indices from the file's first frame),
# and the index of the next frame to publish.
uint32 first_frame
uint32 last_frame
uint32 next_frame

# Frames published since the start, over all loops.
uint64 frames_published

# Replay rate: 1.0 real time, 2.0 twice as fast, 0.0 as fast as the
# subscribers take the messages without loss.
float64 rate

bool loop
uint32 loops_completed

# Data topics of the replay and the number of messages published on each
# since the start, over all loops (same order, same length).
string[] topics
uint64[] message_counts
