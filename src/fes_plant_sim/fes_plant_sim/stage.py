"""
The plant's arithmetic per integration stage, compiled with numba.

One call of ``stage`` evaluates every fast force at a state (the contact points' kinematics,
passive joint moments, muscles, seat cushion, taut arms, sliding feet), solves the constrained
dynamics with the mass matrix and bias forces Pinocchio computed at that state, and advances
the classical RK4 combination. The classes that own these models (chain.Chain, muscles.MuscleSet,
contact.Cushion, plant.Plant) call the same functions, so each formula has one home: here.

Every constant is an argument (numba freezes module globals into its on-disk cache, so a
constant kept elsewhere could go stale), and every function lives in this one file (the cache of a
function is invalidated when its own file changes, not when a callee's file does).

Layouts of the packed arguments: the I_* and F_* indices below (filled by plant.Plant), the
state block ``x`` (rows q0, v0, then the stage's q and v), the work block ``pvd`` (rows
position, velocity, drift of every constraint row) and ``out`` (the O_* indices).
"""

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)

EXP_KNEE = 4.0   # passive moments grow linearly past e^4 (bounded stiffness)

# Integer parameters (``ints``).
I_IX, I_IZ, I_IP, I_NECK, I_CAR0, I_CAR1, I_POINTS, I_SOLES = range(8)
I_MUSCLES, I_PASSIVE, I_SEAT, I_ARMS, I_GROUND, I_SLIDING = range(8, 14)
INT_COUNT = 14
# Float parameters (``floats``).
(F_STOP_DAMPING, F_NECK_K, F_NECK_C, F_OBLIQUITY_K, F_OBLIQUITY_C, F_SEAT_HEIGHT, F_SEAT_FRONT,
 F_SEAT_K, F_SEAT_C, F_SEAT_FRICTION, F_SHEAR_K, F_SHEAR_C, F_HANDLE_X, F_HANDLE_Z, F_REACH,
 F_TRUNK, F_TETHER_K, F_TETHER_C, F_BAUMGARTE, F_HILL, F_ECCENTRIC_ASYMPTOTE, F_ECCENTRIC_SLOPE,
 F_RELEASE_TOLERANCE, F_LANDING_TOLERANCE, F_GROUND_FRICTION) = range(25)
FLOAT_COUNT = 25
# Outputs (``out``): the seat's forces per point (x then z), the taut arms' force, the lowest
# floor normal force at the step's start, the sole points' heights at the step's start, the
# floor's normal force per sole point and horizontal force per foot at the step's start.
O_SEAT_X, O_SEAT_Z = 0, 4
O_TETHER = 8
O_MIN_NORMAL = 10
O_SOLE_Z0 = 11
O_NORMAL = 15
O_HORIZONTAL = 19
OUT_COUNT = 21
SEAT_POINT_COUNT = 4
SOLE_POINT_COUNT = 4
# Status of a stage call.
PROCEED, RELEASE, LANDING, SINKING = 0, 1, 2, 3


@_jit
def exp_linear(x):
    """Return e^x, continued linearly past x = EXP_KNEE so the stiffness stays bounded."""
    if x <= EXP_KNEE:
        return math.exp(x)
    return math.exp(EXP_KNEE) * (1.0 + x - EXP_KNEE)


@_jit
def chain_points(q, v, angles, a_sin, a_cos, fixed, carrier, count, ix, iz, ip, pvd, jac):
    """
    Fill positions, velocities, drifts (``pvd`` rows) and the Jacobian of chain.Chain's rows.

    Link angles psi = angles @ q; a point is the pelvis origin, plus its hip's obliquity offset
    along the pelvis axis, plus a_sin @ sin(psi) + a_cos @ cos(psi) (rows: every point's x,
    then every point's z, then constant extra rows); ``fixed`` holds the constant Jacobian part
    (origin rows, then the obliquity offset's x and z directions times sin and cos of the
    pitch); ``carrier``: each point's obliquity coordinate.
    """
    links, nv = angles.shape
    rows = a_sin.shape[0]
    psi = np.empty(links)
    rate = np.empty(links)
    for link in range(links):
        p = 0.0
        w = 0.0
        for j in range(nv):
            p += angles[link, j] * q[j]
            w += angles[link, j] * v[j]
        psi[link] = p
        rate[link] = w
    sn = np.sin(psi)
    cs = np.cos(psi)
    sp, cp, wp = sn[0], cs[0], rate[0]
    for i in range(rows):
        position = 0.0
        drift = 0.0
        for j in range(nv):
            jac[i, j] = fixed[0, i, j] + fixed[1, i, j] * sp + fixed[2, i, j] * cp
        for link in range(links):
            term = a_sin[i, link] * sn[link] + a_cos[i, link] * cs[link]
            position += term
            drift -= term * rate[link] * rate[link]
            slope = a_sin[i, link] * cs[link] - a_cos[i, link] * sn[link]
            if slope != 0.0:
                for j in range(nv):
                    jac[i, j] += slope * angles[link, j]
        pvd[0, i] = position
        pvd[2, i] = drift
    for k in range(count):
        s = q[carrier[k]]
        s_rate = v[carrier[k]]
        pvd[0, k] += q[ix] + s * sp
        pvd[0, count + k] += q[iz] + s * cp
        # The obliquity offset turns with the pelvis.
        jac[k, ip] += s * cp
        jac[count + k, ip] -= s * sp
        pvd[2, k] += 2.0 * s_rate * wp * cp - s * wp * wp * sp
        pvd[2, count + k] += -2.0 * s_rate * wp * sp - s * wp * wp * cp
    for i in range(rows):
        w = 0.0
        for j in range(nv):
            w += jac[i, j] * v[j]
        pvd[1, i] = w


@_jit
def passive_moments(q, v, joints, table, stop_damping, neck, k_neck, c_neck, car0, car1,
                    k_obliquity, c_obliquity, tau):
    """
    Add the passive joint moments to ``tau``.

    ``table`` rows per joint: range end low, high (rad), end moments low, high (N m), slope
    (1/rad), viscous damping (N m s/rad). Double exponential at both ends with Hunt-Crossley
    stop damping (the end moment grows with the rate of going further in and never pulls),
    viscous damping; the neck's spring-damper; the obliquity's spring-damper on the spread of
    the two hip offsets.
    """
    for i in range(joints.shape[0]):
        j = joints[i]
        angle = q[j]
        rate = v[j]
        low = table[2, i] * exp_linear(table[4, i] * (table[0, i] - angle)) * max(
            0.0, 1.0 - stop_damping * rate)
        high = table[3, i] * exp_linear(table[4, i] * (angle - table[1, i])) * max(
            0.0, 1.0 + stop_damping * rate)
        tau[j] += low - high - table[5, i] * rate
    tau[neck] -= k_neck * q[neck] + c_neck * v[neck]
    moment = k_obliquity * (q[car0] - q[car1]) + c_obliquity * (v[car0] - v[car1])
    tau[car0] -= moment
    tau[car1] += moment


@_jit
def passive_slopes(q, joints, table, stop_damping, slopes):
    """Add each joint's viscous slope (damping plus the stops' Hunt-Crossley part) to slopes."""
    for i in range(joints.shape[0]):
        j = joints[i]
        stops = table[2, i] * exp_linear(table[4, i] * (table[0, i] - q[j])) + \
            table[3, i] * exp_linear(table[4, i] * (q[j] - table[1, i]))
        slopes[j] += table[5, i] + stop_damping * stops


@_jit
def muscle_torques(q, v, index, table, action, hill, asymptote, eccentric, tau):
    """
    Add the generalised torques of the muscles to ``tau``.

    ``table`` rows per muscle: shortening velocity per joint velocity (action sign / maximal
    velocity), optimal angle, 1 / angle width, strength (activation * fitness * maximal
    torque). Torque = strength * Gaussian torque-angle factor * torque-velocity factor (Hill's
    hyperbola while shortening, the saturating branch while lengthening), on the joints of the
    action matrix (dof x muscles).
    """
    for i in range(index.shape[0]):
        j = index[i]
        x = table[0, i] * v[j]
        short = max(x, 0.0)
        long = min(x, 0.0)
        fv = max((1.0 - short) / (1.0 + short / hill), 0.0) * (
            asymptote - (asymptote - 1.0) / (1.0 - eccentric / hill * long))
        d = (q[j] - table[1, i]) * table[2, i]
        torque = table[3, i] * math.exp(-d * d) * fv
        for k in range(action.shape[0]):
            if action[k, i] != 0.0:
                tau[k] += action[k, i] * torque


@_jit
def muscle_damping(q, v, index, table, hill, asymptote, eccentric, damping):
    """Fill -d(torque)/d(velocity) of each muscle about its main joint (N m s/rad, >= 0)."""
    for i in range(index.shape[0]):
        j = index[i]
        x = table[0, i] * v[j]
        if x >= 1.0:
            slope = 0.0
        elif x >= 0.0:
            slope = (1.0 + 1.0 / hill) / ((1.0 + x / hill) * (1.0 + x / hill))
        else:
            r = 1.0 - eccentric / hill * x
            slope = (asymptote - 1.0) * eccentric / hill / (r * r)
        d = (q[j] - table[1, i]) * table[2, i]
        damping[i] = table[3, i] * math.exp(-d * d) * slope * abs(table[0, i])


@_jit
def cushion_forces(x, z, vx, vz, anchor, height, front, stiffness, damping, friction,
                   shear_k, shear_c, fx, fz):
    """
    Fill the cushion's forces on its points (fx, fz; N); zero off the cushion.

    Normal: Hunt and Crossley, k d (1 - c vz) with the depth d (no force step at first touch),
    only pushing; tangential: a spring-damper to each point's anchor bounded by friction times
    the normal force.
    """
    for i in range(x.shape[0]):
        depth = max(height - z[i], 0.0) if x[i] < front else 0.0
        normal = stiffness * depth * max(1.0 - damping * vz[i], 0.0)
        bound = friction * normal
        shear = -shear_k * (x[i] - anchor[i]) - shear_c * vx[i]
        fx[i] = min(max(shear, -bound), bound)
        fz[i] = normal


@_jit
def cushion_slide(x, z, vx, vz, anchor, height, front, stiffness, damping, friction, shear_k):
    """After a step: anchors follow free points and slide with points beyond the bound."""
    for i in range(x.shape[0]):
        depth = max(height - z[i], 0.0) if x[i] < front else 0.0
        normal = stiffness * depth * max(1.0 - damping * vz[i], 0.0)
        reach = friction * normal / shear_k
        anchor[i] = x[i] - min(max(x[i] - anchor[i], -reach), reach)


@_jit
def tether(q, v, ix, iz, ip, trunk, handle_x, handle_z, reach, stiffness, damping, tau):
    """
    Add the straight arms' pull at the shoulder to ``tau``; return its (x, z) force (N).

    A one-sided distance constraint as a stiff spring-damper: zero while the shoulder is
    within the arms' reach of the handles.
    """
    pitch, rate = q[ip], v[ip]
    rx, rz = trunk * math.sin(pitch), trunk * math.cos(pitch)
    dx = handle_x - (q[ix] + rx)
    dz = handle_z - (q[iz] + rz)
    distance = math.hypot(dx, dz)
    stretch = distance - reach
    if stretch <= 0.0:
        return 0.0, 0.0
    ux, uz = dx / distance, dz / distance
    opening = -((v[ix] + rate * rz) * ux + (v[iz] - rate * rx) * uz)
    pull = max(0.0, stiffness * stretch + damping * opening)
    fx, fz = pull * ux, pull * uz
    tau[ix] += fx
    tau[iz] += fz
    tau[ip] += rz * fx - rx * fz
    return fx, fz


@_jit
def cholesky(a):
    """Factor the symmetric positive definite ``a`` in place (lower triangle: L, L L^T = a)."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        d = math.sqrt(s)
        a[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d


@_jit
def forward_solve(low, b):
    """Solve L y = b in place (L: the lower triangle of ``low``)."""
    n = low.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * b[k]
        b[i] = s / low[i, i]


@_jit
def backward_solve(low, b):
    """Solve L^T y = b in place."""
    n = low.shape[0]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= low[k, i] * b[k]
        b[i] = s / low[i, i]


@_jit
def mass_factor(mass_t):
    """Return the Cholesky factor (lower triangle) of the inertia whose transpose is given."""
    nv = mass_t.shape[0]
    low = np.empty((nv, nv))
    for i in range(nv):
        for j in range(i + 1):
            low[i, j] = mass_t[i, j]
    cholesky(low)
    return low


@_jit
def constrained_accelerations(mass_t, force, jac, rows, gamma, a, lam):
    """
    Solve M a = force + J^T lambda, J a = -gamma for a and lambda (J: the ``rows`` of jac).

    ``mass_t``: the transpose of the joint-space inertia (Pinocchio fills M's upper triangle;
    its Eigen storage is column-major, so the transpose is a C-ordered view whose lower
    triangle is read); ``force``: tau minus the bias forces. The Schur complement J M^-1 J^T is
    factored by Cholesky, as Pinocchio's forwardDynamics does.
    """
    nv = mass_t.shape[0]
    k = rows.shape[0]
    low = mass_factor(mass_t)
    z = force.copy()
    forward_solve(low, z)
    y = np.empty((k, nv))           # rows of (L^-1 J^T)^T
    for r in range(k):
        for j in range(nv):
            y[r, j] = jac[rows[r], j]
        forward_solve(low, y[r])
    schur = np.empty((k, k))
    rhs = np.empty(k)
    for r in range(k):
        s = -gamma[r]
        for j in range(nv):
            s -= y[r, j] * z[j]
        rhs[r] = s
        for c in range(r + 1):
            t = 0.0
            for j in range(nv):
                t += y[r, j] * y[c, j]
            schur[r, c] = t
    cholesky(schur)
    forward_solve(schur, rhs)
    backward_solve(schur, rhs)
    for j in range(nv):
        s = z[j]
        for r in range(k):
            s += y[r, j] * rhs[r]
        a[j] = s
    backward_solve(low, a)
    for r in range(k):
        lam[r] = rhs[r]


@_jit
def stage(s, h, x, acc, mass_t, bias, tau_slow, ints, floats, rows, target, slide, touching,
          anchor, angles, a_sin, a_cos, fixed, carrier, m_index, m_table, action, joints,
          p_table, pvd, jac, tau, a, lam, out):
    """
    Evaluate RK4 stage ``s`` (0-3) at the state in x[2], x[3]; return a status.

    Accelerations into ``a``, constraint forces into ``lam``; the RK4 sums in ``acc``; then the
    next stage's state into x[2], x[3] (after stage 3: the step's end state). Stage 0 also fills
    ``out`` and returns RELEASE when a touching sole point pulls or a held foot's force leaves
    its friction cone; stage 3 slides the seat anchors and returns LANDING (a free sole point
    reached the floor) or SINKING (one is deeper than the landing tolerance: split the step,
    anchors untouched).
    """
    nv = x.shape[1]
    q = x[2]
    v = x[3]
    count = ints[I_POINTS]
    soles = ints[I_SOLES]
    chain_points(q, v, angles, a_sin, a_cos, fixed, carrier, count, ints[I_IX], ints[I_IZ],
                 ints[I_IP], pvd, jac)
    for j in range(nv):
        tau[j] = tau_slow[j]
    if ints[I_PASSIVE]:
        passive_moments(q, v, joints, p_table, floats[F_STOP_DAMPING], ints[I_NECK],
                        floats[F_NECK_K], floats[F_NECK_C], ints[I_CAR0], ints[I_CAR1],
                        floats[F_OBLIQUITY_K], floats[F_OBLIQUITY_C], tau)
    if ints[I_MUSCLES]:
        muscle_torques(q, v, m_index, m_table, action, floats[F_HILL],
                       floats[F_ECCENTRIC_ASYMPTOTE], floats[F_ECCENTRIC_SLOPE], tau)
    seat_x = out[O_SEAT_X:O_SEAT_X + SEAT_POINT_COUNT]
    seat_z = out[O_SEAT_Z:O_SEAT_Z + SEAT_POINT_COUNT]
    fx_seat = np.zeros(SEAT_POINT_COUNT)
    fz_seat = np.zeros(SEAT_POINT_COUNT)
    if ints[I_SEAT]:
        first = soles
        cushion_forces(pvd[0, first:count], pvd[0, count + first:2 * count],
                       pvd[1, first:count], pvd[1, count + first:2 * count], anchor,
                       floats[F_SEAT_HEIGHT], floats[F_SEAT_FRONT], floats[F_SEAT_K],
                       floats[F_SEAT_C], floats[F_SEAT_FRICTION], floats[F_SHEAR_K],
                       floats[F_SHEAR_C], fx_seat, fz_seat)
        for i in range(SEAT_POINT_COUNT):
            for j in range(nv):
                tau[j] += jac[first + i, j] * fx_seat[i] + jac[count + first + i, j] * fz_seat[i]
    pull_x = 0.0
    pull_z = 0.0
    if ints[I_ARMS]:
        pull_x, pull_z = tether(q, v, ints[I_IX], ints[I_IZ], ints[I_IP], floats[F_TRUNK],
                                floats[F_HANDLE_X], floats[F_HANDLE_Z], floats[F_REACH],
                                floats[F_TETHER_K], floats[F_TETHER_C], tau)
    if ints[I_SLIDING]:
        for p in range(soles):
            for j in range(nv):
                tau[j] += jac[p, j] * slide[p]
    # Pinocchio's drift of each row, J a = -gamma, with Baumgarte's terms for the error (the
    # last row is the obliquity constraint, whose position is q_left + q_right).
    last = pvd.shape[1] - 1
    pvd[0, last] = q[ints[I_CAR0]] + q[ints[I_CAR1]]
    w = floats[F_BAUMGARTE]
    k = rows.shape[0]
    gamma = np.empty(k)
    for r in range(k):
        row = rows[r]
        gamma[r] = pvd[2, row] + 2.0 * w * pvd[1, row] + w * w * (pvd[0, row] - target[row])
    force = np.empty(nv)
    for j in range(nv):
        force[j] = tau[j] - bias[j]
    constrained_accelerations(mass_t, force, jac, rows, gamma, a, lam[:k])
    status = PROCEED
    q0 = x[0]
    v0 = x[1]
    if s == 0:
        for i in range(SEAT_POINT_COUNT):
            seat_x[i] = fx_seat[i]
            seat_z[i] = fz_seat[i]
        out[O_TETHER] = pull_x
        out[O_TETHER + 1] = pull_z
        normal = out[O_NORMAL:O_NORMAL + soles]
        horizontal = out[O_HORIZONTAL:O_HORIZONTAL + soles // 2]
        normal[:] = 0.0
        horizontal[:] = 0.0
        held = np.zeros(soles // 2, np.bool_)
        for r in range(k):
            row = rows[r]
            if row < soles:
                horizontal[row // 2] = lam[r]
                held[row // 2] = True
            elif count <= row < count + soles:
                normal[row - count] = lam[r]
        lowest = 0.0
        pulls = False
        for p in range(soles):
            out[O_SOLE_Z0 + p] = pvd[0, count + p]
            lowest = min(lowest, normal[p])
            if touching[p] and normal[p] < -floats[F_RELEASE_TOLERANCE]:
                pulls = True
        out[O_MIN_NORMAL] = lowest
        for foot in range(soles // 2):
            if not held[foot]:
                horizontal[foot] = slide[2 * foot] + slide[2 * foot + 1]
            elif abs(horizontal[foot]) > floats[F_GROUND_FRICTION] * (
                    normal[2 * foot] + normal[2 * foot + 1]):
                pulls = True
        if pulls and ints[I_GROUND]:
            status = RELEASE
        for j in range(nv):
            acc[0, j] = v0[j]
            acc[1, j] = a[j]
            q[j] = q0[j] + 0.5 * h * v0[j]
            v[j] = v0[j] + 0.5 * h * a[j]
        return status
    if s == 1 or s == 2:
        half = 0.5 * h if s == 1 else h
        for j in range(nv):
            acc[0, j] += 2.0 * v[j]
            acc[1, j] += 2.0 * a[j]
            q[j] = q0[j] + half * v[j]
            v[j] = v0[j] + half * a[j]
        return status
    c = h / 6.0
    for j in range(nv):
        acc[0, j] += v[j]
        acc[1, j] += a[j]
        q[j] = q0[j] + c * acc[0, j]
        v[j] = v0[j] + c * acc[1, j]
    # The step's end: the points there, sinking or landing sole points, sliding seat anchors.
    chain_points(q, v, angles, a_sin, a_cos, fixed, carrier, count, ints[I_IX], ints[I_IZ],
                 ints[I_IP], pvd, jac)
    landing = False
    if ints[I_GROUND]:
        for p in range(soles):
            if not touching[p]:
                depth = pvd[0, count + p]
                if depth < -floats[F_LANDING_TOLERANCE]:
                    return SINKING
                if depth <= 0.0:
                    landing = True
    if ints[I_SEAT]:
        first = soles
        cushion_slide(pvd[0, first:count], pvd[0, count + first:2 * count],
                      pvd[1, first:count], pvd[1, count + first:2 * count], anchor,
                      floats[F_SEAT_HEIGHT], floats[F_SEAT_FRONT], floats[F_SEAT_K],
                      floats[F_SEAT_C], floats[F_SEAT_FRICTION], floats[F_SHEAR_K])
    return LANDING if landing else PROCEED


@_jit
def largest_damping_rate(mass_t, jac, rows, slopes, guess):
    """
    Return the largest eigenvalue of (constrained inverse inertia) x diag(slopes) (1/s).

    The constrained inverse inertia P = M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1 is symmetric
    positive semi-definite, so the eigenvalues equal those of D^1/2 P D^1/2, found by power
    iteration from ``guess`` (updated to the dominant vector: the next call starts there).
    """
    nv = mass_t.shape[0]
    k = rows.shape[0]
    low = mass_factor(mass_t)
    inverse = np.zeros((nv, nv))
    for c in range(nv):
        e = np.zeros(nv)
        e[c] = 1.0
        forward_solve(low, e)
        backward_solve(low, e)
        inverse[:, c] = e
    through = np.empty((nv, k))     # M^-1 J^T
    for r in range(k):
        for i in range(nv):
            t = 0.0
            for j in range(nv):
                t += inverse[i, j] * jac[rows[r], j]
            through[i, r] = t
    schur = np.empty((k, k))
    for r in range(k):
        for c in range(k):
            t = 0.0
            for j in range(nv):
                t += jac[rows[r], j] * through[j, c]
            schur[r, c] = t
    cholesky(schur)
    root = np.sqrt(np.maximum(slopes, 0.0))
    projected = np.empty((nv, nv))
    for c in range(nv):
        e = through[c].copy()
        forward_solve(schur, e)
        backward_solve(schur, e)
        for i in range(nv):
            t = inverse[i, c]
            for r in range(k):
                t -= through[i, r] * e[r]
            projected[i, c] = root[i] * t * root[c]
    vector = guess.copy()
    norm = math.sqrt(np.sum(vector * vector))
    if norm == 0.0:
        vector[:] = 1.0
        norm = math.sqrt(nv)
    vector /= norm
    value = 0.0
    for _ in range(100):
        image = projected @ vector
        estimate = np.dot(vector, image)
        norm = math.sqrt(np.sum(image * image))
        if norm == 0.0:
            return 0.0
        vector = image / norm
        if abs(estimate - value) <= 1e-9 * abs(estimate):
            value = estimate
            break
        value = estimate
    guess[:] = vector
    return value


@_jit
def period_steps(q, v, mass_t, ints, floats, rows, touching, angles, a_sin, a_cos, fixed,
                 carrier, m_index, m_table, joints, p_table, guess, pvd, jac, chunk, fine,
                 coarse, stiff_stop, stiff_margin, damping_limit):
    """
    Return the RK4 steps for the coming control period of ``chunk`` seconds.

    The fine step while a foot is lifted (its small inertia against the ankle's damping), a
    range end is deep (``stiff_stop`` slopes in) or a seat point is within ``stiff_margin`` of
    the cushion; the coarse step otherwise; and at least as many steps that h times the
    fastest damping rate stays below ``damping_limit`` (RK4 is stable on the negative real
    axis up to 2.78).
    """
    count = ints[I_POINTS]
    soles = ints[I_SOLES]
    chain_points(q, v, angles, a_sin, a_cos, fixed, carrier, count, ints[I_IX], ints[I_IZ],
                 ints[I_IP], pvd, jac)
    stiff = False
    if ints[I_GROUND]:
        for p in range(soles):
            if not touching[p]:
                stiff = True
    for i in range(joints.shape[0]):
        angle = q[joints[i]]
        if p_table[4, i] * (p_table[0, i] - angle) > stiff_stop or \
                p_table[4, i] * (angle - p_table[1, i]) > stiff_stop:
            stiff = True
    if ints[I_SEAT]:
        for p in range(soles, count):
            if pvd[0, count + p] < floats[F_SEAT_HEIGHT] + stiff_margin and \
                    pvd[0, p] < floats[F_SEAT_FRONT] + stiff_margin:
                stiff = True
    step = fine if stiff else max(fine, coarse)
    steps = max(1, int(math.floor(chunk / step + 0.5)))
    slopes = np.zeros(q.shape[0])
    if ints[I_MUSCLES]:
        damping = np.empty(m_index.shape[0])
        muscle_damping(q, v, m_index, m_table, floats[F_HILL], floats[F_ECCENTRIC_ASYMPTOTE],
                       floats[F_ECCENTRIC_SLOPE], damping)
        for i in range(m_index.shape[0]):
            slopes[m_index[i]] += damping[i]
    if ints[I_PASSIVE]:
        passive_slopes(q, joints, p_table, floats[F_STOP_DAMPING], slopes)
    rate = largest_damping_rate(mass_t, jac, rows, slopes, guess)
    return max(steps, int(math.ceil(chunk * rate / damping_limit)))
