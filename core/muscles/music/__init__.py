"""MusIC: muscle forces by interpolation in a database of optimisations, then correction.

The method of Muller, Pontonnier and Dumont ("The MusIC method: a fast and
quasi-optimal solution to the muscle forces estimation problem", Comput.
Methods Biomech. Biomed. Eng. 21(2), 2018; "MusIC method enhancement by a
sensitivity study of its performance", 2018), as CusToM implements it.

Offline, for each coordinate j that muscles cross, a database over a grid of
configurations: k1 values of q_j and k2 values of each coordinate muscularly
coupled to it (crossed by a muscle that crosses j), evenly spaced between
their limits, the other coordinates at 0 (clipped into their range) and every
speed 0. At each node, the static optimisation of the muscles crossing j alone
for a torque of +tau_ref, and of -tau_ref, on j (the other torques left free,
as CusToM does), stored as activation shares a / sum(a).

Online, at a state (q, u) with generalized forces tau:

1. each joint's shares, interpolated multilinearly in its table of the sign of
   tau_j (linearly extrapolated beyond the grid);
2. scaled to the torque with the current coefficients: a_j = s tau_j / (C_j . s),
   C_j the generalized force on j of each muscle at full activation (moment
   arm times its capacity at this state), so that j's muscles produce tau_j;
3. blended: a muscle crossing several joints takes the |tau_j|-weighted mean
   of its a_j;
4. corrected: the activations and controls nearest (least squares) to that
   estimate that produce every generalized force within the bounds, the
   static optimisation's programme with sum (x - estimate)^2 as its criterion
   (:meth:`~kinestream.core.muscles.recruitment.optimization.StaticOptimization.recruit`);
   a frame beyond capacity overflows and is flagged as there.

Databases are built on all cores (workers started from a fresh server process)
and cached on disk under a key of the model, the muscles, the settings and
the code version.

The package: :mod:`.storage` (a database's tables and its .npz file),
:mod:`.cache` (where databases are cached, under what key), :mod:`.build`
(the node problems solved on every core), :mod:`.interpolation` (the tables
looked up at a state) and :mod:`.recruiter` (:class:`~.recruiter.Music`,
steps 1 to 4).
"""
