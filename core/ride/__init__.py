"""The WINX amusement ride: mechanism, seat kinematics, safety envelope, dynamics, profiles."""
