"""The verification suite's tolerances and finite-difference steps, each with its reason.

Relative errors of J, b and tau are per sample: error / (largest magnitude of the Drake value in
that sample), the scale floored at REL_FLOOR times the case's peak so that samples at rest
(where both formulations give an exact zero) do not divide by zero. The loop, force-balance,
finite-difference and audit rows divide by the case's peak (or largest described value) of the
quantity they compare.
"""

from __future__ import annotations

from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT

#: Floor of the per-sample scale, as a fraction of the case's peak magnitude.
REL_FLOOR = 1.0e-6
#: J: two closed forms of the same rational function of the pose, each a handful of flops
#: from the IK angles; measured <= 1.3e-15 (a few eps) on every case. 1e-12 (~4500 eps) leaves
#: room for the amplification near a serial singularity and is 1000x tighter than the
#: project's goal of about 1e-9.
J_TOL = 1.0e-12
#: b: Newton-Euler + virtual work against Drake's recursive Newton-Euler and V^T projection;
#: measured <= 5e-15, same margin as J.
B_TOL = 1.0e-12
#: tau = (J^T)^+ b amplifies the J and b errors by up to cond(J); the id command stops at
#: cond(J) = 1e4, and 1e4 x ~1e-14 gives 1e-10. Measured ~1e-15 at cond ~20, 2e-14 at the
#: near-singular pose (cond ~4e3).
TAU_TOL = 1.0e-10
#: Loop gap |p_W(tip of link i2) - p_W(C_i)| over the longest link: IK closes the loop
#: exactly, Drake's pose composition leaves rounding (~1e-15 relative); 1e-13 ~ 500 eps.
LOOP_POSITION_TOL = 1.0e-13
#: Solver residuals |A v| and |A vdot + Adot v| over the case's peak speed / acceleration of the
#: points C_i: the same linear solves that produced v and vdot, so rounding only (measured
#: <= 6e-16); 1e-12 flags a badly conditioned chain block.
LOOP_VELOCITY_TOL = 1.0e-12
LOOP_ACCELERATION_TOL = 1.0e-12
#: tau_tree - B tau - A^T lambda over the case's peak |tau_tree|: the platform rows are
#: J^T tau = b with the min-norm torques (rounding x cond(J)), the chain rows the lambda solve;
#: measured <= 5e-15, 1e-12 covers cond(J) up to ~1e3 more than the suite's worst.
FORCE_BALANCE_TOL = 1.0e-12
#: Step of the finite differences in time of Drake's frame positions (rows vel-fd, acc-fd), as
#: a fraction of the case's time scale. Interior samples use
#: the 5-point central stencil, the first and last sample a 6-point one-sided stencil inside
#: the trajectory's time range (the presets are not smooth across their ends: the preload
#: quintic is clipped, only C^2 there). Errors, relative to the case's peak speed V or
#: acceleration A of the points, with |p| <~ 0.3 m the coordinates and eps_p ~ 1e-16 m the
#: rounding of one FK position:
#:   velocity:     truncation h^4 |p^(5)| / 30,  round-off ~1.5 eps_p / (h V);
#:   acceleration: truncation h^4 |p^(6)| / 90,  round-off ~5.3 eps_p / (h^2 A).
#: At h = 1e-3 of the duration the measured errors are <= 5e-10 for velocities (truncation on
#: the 0.5 s circles: 8e-12 at h / 3, 3e-8 at 3 h, as h^4) and <= 3e-8 for accelerations
#: (truncation on the circles, 2e-6 at 3 h; round-off on the paper's 0.04 s move and the single
#: pose, 6e-9 - 2e-8, 1.5e-7 at h / 3, as 1/h^2). 1e-3 balances the two for the accelerations.
FD_STEP = 1.0e-3
#: vel-fd: 20x the measured worst (5e-10); a velocity map wrong by 1e-7 of the peak speed in
#: one passive rate shows.
FD_VELOCITY_TOL = 1.0e-8
#: acc-fd: 30x the measured worst (3e-8).
FD_ACCELERATION_TOL = 1.0e-6
#: Model audit (rrr_drake.verification.audit): Drake's values read back from the plant against
#: the mechanism file, relative to the largest value of the quantity. Masses, gravity, gear
#: ratios and rotor inertias go through the SDF as shortest round-trip decimals and come back
#: exact (measured 0); inertias about the centroid are one shift of Drake's spatial inertia
#: (a few eps); lengths and attachments measured at the IK poses carry the rounding of Drake's
#: pose composition (~1e-16 of a link). 1e-12 is ~4500 eps; a described value changed in its
#: twelfth digit shows.
AUDIT_TOL = 1.0e-12
#: tau-expected: the hand-computed torques of the hand cases against both formulations. The
#: derivations neglect the links they call negligible (1e-9 kg, 1e-12 kg m^2 in
#: verify/mechanisms/hand*.toml): their weight and d'Alembert forces, ~1e-9 kg x (g + a)
#: ~1e-7 N over the platform's ~1 N - 100 N, are < 1e-8 of the torques; rounding is ~1e-15.
#: 1e-7 is 10x the neglected terms and 1e6 below any unit or sign error (a factor 2 or more).
HAND_TAU_TOL = 1.0e-7
#: Floor of the speed and acceleration scales of the vel-fd / acc-fd rows and of the loop-vel /
#: loop-acc residuals, as a fraction of longest link / time scale (and / time scale^2): a pose
#: at rest has no speed to be relative to, and a subsampled move can land only on samples of
#: zero acceleration (the preload quintic at 3 samples: both ends and the midpoint). Every
#: moving case's peak is above the floor (the slowest, the near-singular pose, 0.05 m/s against
#: 0.02 m/s), so only the poses at rest use it; there the FD round-off (~eps |p| / h ~ 1e-13
#: m/s) stays ~1e-11 of it, and the loop residuals (rounding of the terms A vdot, Adot v, at
#: most ~eps (|a| + |v|^2 / L)) ~1e-15 of it.
FD_SCALE_FLOOR = 1.0e-2


def speed_floor(length: float, time_scale: float) -> float:
    """The smallest speed scale of a case, m/s: FD_SCALE_FLOOR x longest link / time scale."""
    return FD_SCALE_FLOOR * length / time_scale


def acceleration_floor(length: float, time_scale: float) -> float:
    """The smallest acceleration scale of a case, m/s^2: FD_SCALE_FLOOR x length / time^2."""
    return FD_SCALE_FLOOR * length / time_scale**2


#: Samples kept per case by ``--quick`` unless the case sets ``quick_samples``.
QUICK_MAX_SAMPLES = 41
#: A case with expect_singular and no expect_cond_min must reach at least this cond(J).
DEFAULT_EXPECT_COND_MIN = 1.0e3

TOLERANCES = {
    "J": J_TOL,
    "b": B_TOL,
    "tau": TAU_TOL,
    "loop-pos": LOOP_POSITION_TOL,
    "loop-vel": LOOP_VELOCITY_TOL,
    "loop-acc": LOOP_ACCELERATION_TOL,
    "force-balance": FORCE_BALANCE_TOL,
    "rel_floor_fraction": REL_FLOOR,
    "cond_limit": DEFAULT_COND_LIMIT,
    "vel-fd": FD_VELOCITY_TOL,
    "acc-fd": FD_ACCELERATION_TOL,
    "fd_step_fraction": FD_STEP,
    "working-mode": 0,
    "audit": AUDIT_TOL,
    "tau-expected": HAND_TAU_TOL,
}

#: One line per tolerance, printed under the table.
TOLERANCE_NOTES = (
    f"J, b: {J_TOL:.0e} relative per sample (measured errors are a few eps; the project asks "
    "for about 1e-9 or better)",
    f"tau: {TAU_TOL:.0e} (min-norm torques amplify J and b errors by up to cond(J))",
    f"loop-pos: {LOOP_POSITION_TOL:.0e} of the longest link; loop-vel, loop-acc (solver "
    f"residuals): {LOOP_VELOCITY_TOL:.0e} of the peak speed / acceleration of the points C_i "
    f"(at least {FD_SCALE_FLOOR:g} x longest link / time scale, / time scale^2)",
    f"force-balance (solver residual): {FORCE_BALANCE_TOL:.0e} of the peak generalized force",
    f"vel-fd: {FD_VELOCITY_TOL:.0e}; acc-fd: {FD_ACCELERATION_TOL:.0e} of the peak speed / "
    f"acceleration (finite differences of Drake's frame positions, h = {FD_STEP:.0e} x "
    "duration: truncation ~h^4, round-off ~eps |p| / h, / h^2)",
    f"audit-*: {AUDIT_TOL:.0e} of the largest described value (Drake's plant read back against "
    "the mechanism file read with tomllib); working-mode: no chain on any sample on the other "
    "side of O_i -> C_i than the file's elbow",
    f"tau-expected: {HAND_TAU_TOL:.0e} of the peak hand-computed torque (the neglected link "
    "masses leave < 1e-8)",
    f"relative errors of J, b, tau are per sample, the scale floored at {REL_FLOOR:.0e} x the "
    "case's peak",
)
