"""Muscle recruitment by static optimisation, frame by frame.

At each frame the muscle activations a (M,) and actuator controls c (K,) solve

    minimise   J(a, c)
    subject to R(q)^T (F_opt a) + G(q) c + s+ - s- = tau,
               a_min <= a <= a_max,  c_min <= c <= c_max,  s+, s- >= 0,

where R (M, n) are the moment arms, F_opt (M,) each muscle's optimal force
(its maximal isometric force, or with ``physiology`` its rigid-tendon
force-length-velocity capacity, as OpenSim's static optimisation), G (n, K)
the actuators' generalized forces at unit control and tau (n,) the joint
torques. Equations are written for every coordinate that is not locked.

The overflow s+ - s- (n,) is the torque that neither the muscles nor the
actuators can produce. It is priced by an exact penalty (a large linear cost),
so it is zero whenever the torque is feasible and otherwise as small as
possible: a frame beyond the model's capacity is solved, never refused, and
flagged ``overflow``.

Criteria (:mod:`.criteria`):

* :class:`~.criteria.PolynomialCriterion`: ``J = sum |a_i|^p + sum |c_k|^p``
  (OpenSim's ``activation_exponent``; the controls of OpenSim's residual
  actuators take part with the same exponent). p = 2 is one quadratic
  programme per block (:mod:`.programme`), overflow variables included,
  solved by DAQP (a dual active-set solver for small dense programmes)
  from the previous frame's active bounds: a few exchanges a frame, within
  capacity or beyond it. Other p >= 1 are solved by sequential quadratic
  programming (:mod:`.sqp`): each step minimises the second-order model of J
  on the (linear) constraints, then a backtracking line search on J along
  the step keeps every iterate feasible, so J decreases monotonically.
* :class:`~.criteria.MinMax` (Rasmussen, Damsgaard, Voigt 2001): minimise the
  largest activation t (with the actuators priced as ``sum |c_k|``): a linear
  programme, solved by HiGHS's simplex from the last frame's basis; then,
  with those controls and that largest activation, the activations of least
  ``sum a^2`` (the min/max solution is not unique below the maximum), a
  quadratic programme on DAQP (:mod:`.min_max`, :mod:`.highs`).

The problem falls apart into independent blocks (:mod:`.blocks`: connected
components of the structure of [R^T, G]: gait2392 has the pelvis with its
residuals, each leg and the lumbar joint), each solved as its own programme:
smaller, better scaled and warm-started on its own. Min/max is then min/max
in every block: the largest activation overall is still the least possible.

:class:`~.optimization.StaticOptimization` is the front: one frame's
coefficients, its blocks solved, its :class:`~.solution.Solution`.
"""
