"""The MLS-MPM substep (Hu et al. 2018) in Taichi, for K batched copies of one scene.

Read it like Taichi's examples/simulation/mpm3d.py: constants -> fields -> one substep
kernel with P2G / grid / G2P marked. Differences, each for a reason:

* Fields are allocated per engine with a ``ti.FieldsBuilder`` (several scenes per process),
  sized in buckets (powers of two) so that scenes of similar size share compiled kernels
  through Taichi's offline cache and the in-process :func:`acquire` pool.
* Everything that changes between scenes (dt, dx, domain size, gravity, material
  parameters, plate/fork geometry) is a kernel argument or lives in a field, never a Python
  constant captured at compile time, so one compiled kernel serves every scene.
* P2G scatters momentum and mass as 64-bit fixed point. Integer atomic adds commute, so the
  result does not depend on thread scheduling: bit-identical runs on any thread count.
* Units are SI (m, s, kg). The grid origin is the domain's lower corner.
"""

import weakref
from collections import defaultdict

import taichi as ti

from .materials import DRUCKER_PRAGER, ELASTIC, ROW, SNOW, VISCOPLASTIC, VISCOUS, VON_MISES

# -- constants --------------------------------------------------------------------------
MAX_MATERIALS = 16  # rows of the material table
MAX_FORK_BOXES = 8  # boxes of the fork's SDF
WALL_CELLS = 3  # free-slip layer at the domain walls, cells (mpm3d's `bound`)
FORK_STATE = 24  # floats per copy in `fork_state` (layout below)
FORK_CHUNK = 64  # substeps of fork states uploaded at once (one numpy -> field copy)
Q_BITS = 30  # fixed point: one reference particle mass (x 1 m/s) = 2^30 counts
WRENCH_SCALE = float(2**40)  # fixed point of the F/T impulse accumulator: counts per N s
NO_BAD = 2**31 - 1  # `bad` when no particle diverged
BLOCK = 4  # grid nodes per side of an activity block (grid buckets are multiples of 16)

# fork_state layout (per copy): tip position (3) | tip rotation, row-major (9) |
# tip linear velocity (3) | angular velocity (3) | sensor origin (3) | active | friction |
# cutting (1 while the plan's phase is a stroke into the plate: a cut, which leaves a crack)
FS_POS, FS_ROT, FS_VEL, FS_OMEGA, FS_SENSOR, FS_ACTIVE, FS_MU, FS_CUTTING = 0, 3, 12, 15, 18, 21, 22, 23

# world layout: ground z, ground friction, has ground | plate centre (3), radius, rim width,
# rim height, thickness, friction, has plate | contact skin | fork bounding radius, number of
# fork boxes, fork skin | fork bounding box in the tip frame (lo 3, hi 3)
W_GROUND_Z, W_GROUND_MU, W_HAS_GROUND = 0, 1, 2
W_PLATE_C, W_PLATE_R, W_PLATE_RW, W_PLATE_RH, W_PLATE_T, W_PLATE_MU, W_HAS_PLATE = 3, 6, 7, 8, 9, 10, 11
W_SKIN, W_FORK_R, W_FORK_NBOX, W_FORK_SKIN = 12, 13, 14, 15
W_FORK_LO, W_FORK_HI = 16, 19  # tip-frame bounding box of the fork boxes, m
# side-aware transfers (CPIC): on/off, band half-width (m), the blade sheet's tip-frame box:
# lo (3), hi (3) (the tines: x across the row, y the face normal, z along the tines)
W_SIDE, W_SIDE_BAND, W_BLADE_LO, W_BLADE_HI = 24, 25, 26, 29
# plane strain along y: 1 -> no velocity along y and no variation along it (a 2-D experiment)
W_PLANE_STRAIN = 22
# the blade sheet's outline in the tip frame's x-z plane: three stations (z, x_lo, x_hi) from its
# back to its tip, m, straight between them (the row of tines narrows toward the tips)
W_BLADE_OUTLINE = 32
WORLD = 41

# crack layout (per copy): the plane a cut left, unit normal (3) and offset (1) (n . x = d,
# scene frame) | two in-plane axes (3 + 3) | the mask's centre, the tip where the cut began (3),
# m | 1 once a cut has begun
CG_N, CG_D, CG_E1, CG_E2, CG_O, CG_HAS = 0, 3, 4, 7, 10, 13
CRACK_GEO = 16
# The area the blade swept, a raster in the crack's plane: CRACK_CELLS^2 cells of half a grid
# cell each, centred on CG_O (+-16 dx: a stroke's length and the blade's, with room)
CRACK_CELLS = 64


def bucket(n: int, floor: int = 16384) -> int:
    """Smallest power of two >= max(n, floor).

    The floor puts every small scene in one bucket, so one compiled kernel serves them all
    (the loops run over the particles and nodes in use, not over the allocation)."""
    b = floor
    while b < n:
        b *= 2
    return b


def batch_bucket(k: int) -> int:
    """Copies an engine holds for a scene of k: the next power of two (few compiled variants)."""
    b = 1
    while b < k:
        b *= 2
    return b


def grid_bucket(n: int) -> int:
    """Grid size along one axis: at least 64 nodes, else rounded up to a multiple of 16."""
    return max(64, -(-n // 16) * 16)


#: every constitutive model compiled in
ALL_KINDS = (1 << ELASTIC) | (1 << VON_MISES) | (1 << SNOW) | (1 << DRUCKER_PRAGER) | (1 << VISCOUS) | (1 << VISCOPLASTIC)


def kinds_mask(kinds: set[int]) -> int:
    """Models to compile for a scene: the lean fluid kernel when every material is a
    Newtonian fluid, else all of them (two kernel variants in all, so the offline cache and
    the engine pool are shared by every scene)."""
    return (1 << VISCOUS) if kinds == {VISCOUS} else ALL_KINDS


@ti.func
def _box_sdf(p, c, h, angle, radius):
    """Signed distance and outward unit normal of a box (centre c, half h) turned by ``angle``
    about y and rounded by ``radius`` (the rounding inside h)."""
    ca, sa = ti.cos(angle), ti.sin(angle)
    d0 = p - c
    d = ti.Vector([ca * d0[0] - sa * d0[2], d0[1], sa * d0[0] + ca * d0[2]])  # R^T (p - c)
    q = ti.abs(d) - (h - radius)
    qo = ti.max(q, 0.0)
    out = qo.norm()
    inside = ti.min(ti.max(q[0], ti.max(q[1], q[2])), 0.0)
    n = ti.Vector([0.0, 0.0, 0.0])
    if out > 0:
        n = qo / out * ti.math.sign(d)
    else:
        a = 0
        if q[1] > q[a]:
            a = 1
        if q[2] > q[a]:
            a = 2
        n[a] = ti.math.sign(d[a])
        if n[a] == 0:
            n[a] = 1.0
    nw = ti.Vector([ca * n[0] + sa * n[2], n[1], -sa * n[0] + ca * n[2]])  # R n
    return out + inside - radius, nw


@ti.func
def _box2_sdf(r, z, cr, cz, hr, hz):
    """2-D box SDF in (r, z) and its gradient (dr, dz)."""
    dr, dz = r - cr, z - cz
    qr, qz = ti.abs(dr) - hr, ti.abs(dz) - hz
    o = ti.Vector([ti.max(qr, 0.0), ti.max(qz, 0.0)])
    on = o.norm()
    g = ti.Vector([0.0, 0.0])
    if on > 0:
        g = o / on * ti.Vector([ti.math.sign(dr), ti.math.sign(dz)])
    elif qr > qz:
        g = ti.Vector([ti.math.sign(dr), 0.0])
    else:
        g = ti.Vector([0.0, ti.math.sign(dz)])
    return on + ti.min(ti.max(qr, qz), 0.0), g


@ti.func
def _coulomb(v, v_obj, n, mu, vn_min):
    """Grid-node velocity after contact with a rigid surface (normal n, velocity v_obj).

    Relative motion along n below ``vn_min`` (0 at the surface) is removed, and the
    tangential part shrinks by mu times the removed normal speed (Coulomb); mu > 10 means
    sticky (FluidLab's convention). Separating motion is free.
    """
    v_rel = v - v_obj
    vn = v_rel.dot(n)
    out = v
    if vn < vn_min:
        vt = v_rel - vn * n
        vt_norm = vt.norm()
        if mu > 10.0 or vt_norm < 1e-10:
            vt = ti.Vector([0.0, 0.0, 0.0])
        else:
            vt *= ti.max(0.0, 1.0 - mu * (vn_min - vn) / vt_norm)
        out = v_obj + vt + vn_min * n
    return out


# -- return mappings on principal stretches s (3,) -----------------------------------------
@ti.func
def _von_mises(s, par):
    """PlasticineLab: project the Hencky strain onto the von Mises cylinder |dev eps| <= eps_y."""
    eps = ti.log(ti.max(ti.abs(s), 0.05))
    eps_hat = eps - eps.sum() / 3.0
    nrm = eps_hat.norm() + 1e-20
    dg = nrm - par[3]
    out = s
    if dg > 0:
        out = ti.exp(eps - dg / nrm * eps_hat)
    return out


@ti.func
def _snow(s, par, jp):
    """mpm128: clamp stretches to [1 - theta_c, 1 + theta_s]; the clamped part goes to J_p."""
    out = s
    for d in ti.static(range(3)):
        c = ti.min(ti.max(s[d], 1.0 - par[3]), 1.0 + par[4])
        jp *= s[d] / c
        out[d] = c
    return out, jp


@ti.func
def _drucker_prager(s, par, jp):
    """Klar et al. 2016 / taichi_elements sand, with the cone apex moved by cohesion.

    jp is the log-volume correction of Tampubolon et al. 2017 (volume gained in tension)."""
    mu, la, alpha, apex = par[1], par[2], par[3], par[4]
    eps = ti.log(ti.max(ti.abs(s), 1e-4))
    tr_raw = eps.sum() + jp
    tr = tr_raw - apex
    eps_hat = eps - tr_raw / 3.0
    nrm = eps_hat.norm() + 1e-20
    out = s
    jp_new = 0.0
    if tr >= 0.0:  # beyond the apex: no shear or tensile resistance left
        jp_new = tr
        out = ti.Vector([1.0, 1.0, 1.0]) * ti.exp(apex / 3.0)
    else:
        dg = nrm + (3.0 * la + 2.0 * mu) / (2.0 * mu) * tr * alpha
        if dg > 0:
            out = ti.exp(eps - dg / nrm * eps_hat)
    return out, jp_new


@ti.func
def _herschel_bulkley(s, par, dt):
    """Yue et al. 2015: relax dev eps beyond yield by x solving (shear-stress form)
    2 G (|dev eps| - x) = sqrt2 (tau_y + k (sqrt2 x / dt)^n)."""
    mu, ty, k, n = par[1], 1.41421356 * par[3], par[4], par[5]
    eps = ti.log(ti.max(ti.abs(s), 1e-3))
    tr = eps.sum()
    eps_hat = eps - tr / 3.0
    nrm = eps_hat.norm()
    s_trial = 2.0 * mu * nrm
    out = s
    if s_trial > ty:
        x = 0.0
        if n == 1.0:  # Bingham: linear in x
            x = (s_trial - ty) / (2.0 * mu + 2.0 * k / dt)
        else:
            # g(x) = 2 G (nrm - x) - tau_y - sqrt2 k (sqrt2 x / dt)^n falls in x and has its
            # root in [0, (s_trial - tau_y) / 2G] (the elastic bound: no viscous stress).
            # Newton kept inside the bracket (bisection when it leaves it): ~4 iterations
            # reach f32 precision where plain bisection took 24 power evaluations.
            lo, hi = 0.0, (s_trial - ty) / (2.0 * mu)
            x = hi
            a = 1.41421356 * k * ti.pow(1.41421356 / dt, n)  # g = 2G(nrm - x) - ty - a x^n
            for _ in range(12):
                xn = ti.pow(x, n)
                g = 2.0 * mu * (nrm - x) - ty - a * xn
                if g > 0:
                    lo = x
                else:
                    hi = x
                dg = -2.0 * mu - a * n * xn / ti.max(x, 1e-30)
                x_new = x - g / dg
                if not (x_new > lo and x_new < hi):
                    x_new = 0.5 * (lo + hi)
                if ti.abs(x_new - x) <= 1e-6 * hi:
                    x = x_new
                    break
                x = x_new
        out = ti.exp(tr / 3.0 + eps_hat * (1.0 - x / nrm))
    return out


@ti.data_oriented
class Engine:
    """Fields and kernels of one scene: ``batch`` copies, up to ``capacity`` particles in all.

    Args:
        capacity: particle slots (all copies together).
        grid: nodes per axis (nx, ny, nz) of one copy's grid (a bucket >= the domain).
        batch: number of copies K.
        parts: partial momentum grids per copy (CPU: one per thread, so that one copy's
            particles are scattered by every thread without atomics); 1 with atomics (GPU).
    """

    def __init__(self, capacity: int, grid: tuple[int, int, int], batch: int, parts: int = 1):
        self.capacity, self.grid, self.batch, self.parts = capacity, tuple(grid), batch, max(1, int(parts))
        fb = ti.FieldsBuilder()
        # -- particles ---------------------------------------------------------------
        self.x = ti.Vector.field(3, ti.f32)  # position, m
        self.v = ti.Vector.field(3, ti.f32)  # velocity, m/s
        self.C = ti.Matrix.field(3, 3, ti.f32)  # APIC affine velocity gradient, 1/s
        self.F = ti.Matrix.field(3, 3, ti.f32)  # (elastic) deformation gradient
        self.Jp = ti.field(ti.f32)  # fluid J | snow plastic J | sand log-volume correction
        self.vol = ti.field(ti.f32)  # rest volume, m^3
        self.mat = ti.field(ti.i32)  # row of the material table
        self.A = ti.Matrix.field(3, 3, ti.f32)  # this substep's APIC affine term (stress + mass C), kg/s
        # the side of the fork's blade the particle is on while it is near the blade (+1 / -1 in
        # the tip frame's y, the tines' face normal), 0 elsewhere (CPIC's particle tag)
        self.side = ti.field(ti.i32)
        # The particle's side (+1 / -1) of its copy's crack while it is within the crack's zone
        # (the band about the plane, over the area the blade swept), 0 elsewhere. Taken once on
        # entering the zone and kept while there, so that the halves do not share grid nodes
        # again after the blade has gone.
        self.crack_side = ti.field(ti.i32)
        fb.dense(ti.i, capacity).place(self.x, self.v, self.C, self.F, self.Jp, self.vol, self.mat, self.A, self.side,
                                       self.crack_side)
        # -- grid (K copies) -----------------------------------------------------------
        self.grid_p = ti.Vector.field(4, ti.i64)  # fixed-point momentum (3) and mass, per part
        self.grid_v = ti.Vector.field(3, ti.f32)  # node velocity after the grid step, m/s
        fb.dense(ti.ijkl, (batch * self.parts,) + self.grid).place(self.grid_p)
        fb.dense(ti.ijkl, (batch,) + self.grid).place(self.grid_v)
        # A second velocity field for cracks (multi-field MPM, Nairn 2003): a node near a crack
        # holds its own side's food in grid_p / grid_v and, here, the food of the other side whose
        # stencil reaches across. Each side then moves on a full stencil (a free surface that
        # conserves momentum), and the two fields meet only by contact.
        self.grid_p2 = ti.Vector.field(4, ti.i64)
        self.grid_v2 = ti.Vector.field(3, ti.f32)
        fb.dense(ti.ijkl, (batch,) + self.grid).place(self.grid_p2, self.grid_v2)
        self.live = ti.field(ti.i32)  # 0: the copy is frozen (its plan is done): skipped
        fb.dense(ti.i, batch).place(self.live)
        # The crack a cut left, a property of space per copy (CG_* layout): where the blade's
        # faces swept, a particle does not share grid nodes across the plane.
        self.crack_geo = ti.field(ti.f32)
        fb.dense(ti.ij, (batch, CRACK_GEO)).place(self.crack_geo)
        self.crack_mask = ti.field(ti.i32)  # 1 where the blade's sheet has passed
        fb.dense(ti.ijk, (batch, CRACK_CELLS, CRACK_CELLS)).place(self.crack_mask)
        # 1 where some particle scattered into a BLOCK^3 block this substep: the grid pass
        # visits only those (food covers a few percent of a plate's domain).
        self.active = ti.field(ti.i32)
        fb.dense(ti.ijkl, (batch,) + tuple(g // BLOCK for g in self.grid)).place(self.active)
        # -- materials, rigid bodies, sensor ------------------------------------------
        self.mat_kind = ti.field(ti.i32)  # constitutive model (materials.ELASTIC ...)
        self.mat_par = ti.Vector.field(ROW, ti.f32)  # Material.row(): density first
        fb.dense(ti.i, MAX_MATERIALS).place(self.mat_kind, self.mat_par)
        self.world = ti.field(ti.f32)  # ground / plate / skin / fork size (W_* layout)
        fb.dense(ti.i, WORLD).place(self.world)
        # centre (3), half extents (3), tip frame, m; turn about y, rad; rounding radius, m
        self.fork_box = ti.Vector.field(8, ti.f32)
        fb.dense(ti.i, MAX_FORK_BOXES).place(self.fork_box)
        self.fork_state = ti.field(ti.f32)  # per substep of a chunk, per copy: pose, velocity, sensor
        self.wrench = ti.Vector.field(6, ti.i64)  # per copy: impulse on fork (3), moment (3)
        fb.dense(ti.i, batch).place(self.wrench)
        fb.dense(ti.ijk, (FORK_CHUNK, batch, FORK_STATE)).place(self.fork_state)
        self.bad = ti.field(ti.i32)  # smallest index of a diverged particle, or NO_BAD
        self.bad_reason = ti.field(ti.i32)  # 1 NaN/inf, 2 faster than dx/dt, 3 left the domain
        fb.dense(ti.i, 1).place(self.bad, self.bad_reason)
        self._tree = fb.finalize()
        self.bad.fill(NO_BAD)

    def destroy(self) -> None:
        """Free the fields (the engine must not be used afterwards)."""
        self._tree.destroy()

    # -- the fork's blade, for side-aware transfers (CPIC, Hu et al. 2018) ----------------
    @ti.func
    def _fork_tip(self, b, row):
        return ti.Vector([self.fork_state[row, b, FS_POS + a] for a in ti.static(range(3))])

    @ti.func
    def _fork_rot(self, b, row):
        return ti.Matrix(
            [[self.fork_state[row, b, FS_ROT + 3 * r_ + c_] for c_ in ti.static(range(3))] for r_ in ti.static(range(3))]
        )

    @ti.func
    def _fork_vel(self, b, row):
        return ti.Vector([self.fork_state[row, b, FS_VEL + a] for a in ti.static(range(3))])

    @ti.func
    def _fork_omega(self, b, row):
        return ti.Vector([self.fork_state[row, b, FS_OMEGA + a] for a in ti.static(range(3))])

    @ti.func
    def _over_blade(self, pl):
        """1 if a tip-frame point lies over the blade sheet (within its outline in x-z), else 0."""
        out = 0
        z0, z1, z2 = self.world[W_BLADE_OUTLINE], self.world[W_BLADE_OUTLINE + 3], self.world[W_BLADE_OUTLINE + 6]
        if pl[2] >= z0 and pl[2] <= z2:
            k = W_BLADE_OUTLINE  # the span [z0, z1] or [z1, z2] that holds pl's z
            if pl[2] > z1:
                k = W_BLADE_OUTLINE + 3
            za, zb = self.world[k], self.world[k + 3]
            t = 0.0
            if zb > za:
                t = (pl[2] - za) / (zb - za)
            x_lo = self.world[k + 1] + t * (self.world[k + 4] - self.world[k + 1])
            x_hi = self.world[k + 2] + t * (self.world[k + 5] - self.world[k + 2])
            if pl[0] >= x_lo and pl[0] <= x_hi:
                out = 1
        return out

    @ti.func
    def _grow_crack(self, b, row, dx):
        """Copy b's crack: set on the first substep of a cutting stroke that moves the blade along
        its own faces (a blade moving along its normal pushes; a flip's slide under an item
        separates it from the plate, not from itself), then grown by the blade sheet's area on
        every such substep while the blade stays in that plane."""
        if self.fork_state[row, b, FS_ACTIVE] > 0 and self.fork_state[row, b, FS_CUTTING] > 0:
            Rm = self._fork_rot(b, row)
            tip = self._fork_tip(b, row)
            vel = self._fork_vel(b, row)
            n_w = Rm @ ti.Vector([0.0, 1.0, 0.0])
            speed = vel.norm()
            if speed > 1e-6 and ti.abs(n_w.dot(vel)) < 0.5 * speed:
                ok = 1
                if self.crack_geo[b, CG_HAS] == 0:
                    e1 = Rm @ ti.Vector([1.0, 0.0, 0.0])
                    e2 = Rm @ ti.Vector([0.0, 0.0, 1.0])
                    for a in ti.static(range(3)):
                        self.crack_geo[b, CG_N + a] = n_w[a]
                        self.crack_geo[b, CG_E1 + a] = e1[a]
                        self.crack_geo[b, CG_E2 + a] = e2[a]
                        self.crack_geo[b, CG_O + a] = tip[a]
                    self.crack_geo[b, CG_D] = n_w.dot(tip)
                    self.crack_geo[b, CG_HAS] = 1.0
                else:
                    n0 = ti.Vector([self.crack_geo[b, CG_N + a] for a in ti.static(range(3))])
                    # one crack per copy: a stroke in another plane does not extend it
                    if n0.dot(n_w) < 0.99 or ti.abs(n0.dot(tip) - self.crack_geo[b, CG_D]) > 0.25 * self.world[W_SIDE_BAND]:
                        ok = 0
                if ok == 1:
                    e1 = ti.Vector([self.crack_geo[b, CG_E1 + a] for a in ti.static(range(3))])
                    e2 = ti.Vector([self.crack_geo[b, CG_E2 + a] for a in ti.static(range(3))])
                    o = ti.Vector([self.crack_geo[b, CG_O + a] for a in ti.static(range(3))])
                    h = 0.5 * dx
                    half = 0.5 * CRACK_CELLS
                    # the sheet's corners in mask cells, then every cell centre of their box
                    # that lies on the sheet
                    lo = ti.Vector([1e9, 1e9])
                    hi = ti.Vector([-1e9, -1e9])
                    for cx, cz in ti.static(((0, 0), (0, 1), (1, 0), (1, 1))):
                        corner = tip + Rm @ ti.Vector([self.world[W_BLADE_LO if cx == 0 else W_BLADE_HI], 0.0,
                                                       self.world[(W_BLADE_LO if cz == 0 else W_BLADE_HI) + 2]])
                        uv = ti.Vector([e1.dot(corner - o), e2.dot(corner - o)]) / h + half
                        lo = ti.min(lo, uv)
                        hi = ti.max(hi, uv)
                    i0 = ti.max(0, ti.cast(ti.floor(lo[0]), ti.i32))
                    i1 = ti.min(CRACK_CELLS - 1, ti.cast(ti.floor(hi[0]), ti.i32))
                    j0 = ti.max(0, ti.cast(ti.floor(lo[1]), ti.i32))
                    j1 = ti.min(CRACK_CELLS - 1, ti.cast(ti.floor(hi[1]), ti.i32))
                    for i in range(i0, i1 + 1):
                        for j in range(j0, j1 + 1):
                            c = o + ((i + 0.5 - half) * h) * e1 + ((j + 0.5 - half) * h) * e2
                            pl = Rm.transpose() @ (c - tip)
                            if self._over_blade(pl) == 1:
                                self.crack_mask[b, i, j] = 1

    @ti.func
    def _crack_distance(self, b, xw):
        """Signed distance of the point xw from copy b's crack plane, m."""
        return (self.crack_geo[b, CG_N] * xw[0] + self.crack_geo[b, CG_N + 1] * xw[1]
                + self.crack_geo[b, CG_N + 2] * xw[2] - self.crack_geo[b, CG_D])

    @ti.func
    def _in_crack_zone(self, p, b, dx):
        """1 if particle p lies within the band about copy b's crack, where the blade swept."""
        out = 0
        if self.crack_geo[b, CG_HAS] > 0:
            xp = self.x[p]
            if ti.abs(self._crack_distance(b, xp)) < self.world[W_SIDE_BAND]:
                e1 = ti.Vector([self.crack_geo[b, CG_E1 + a] for a in ti.static(range(3))])
                e2 = ti.Vector([self.crack_geo[b, CG_E2 + a] for a in ti.static(range(3))])
                o = ti.Vector([self.crack_geo[b, CG_O + a] for a in ti.static(range(3))])
                half = 0.5 * CRACK_CELLS
                i = ti.cast(ti.floor(e1.dot(xp - o) / (0.5 * dx) + half), ti.i32)
                j = ti.cast(ti.floor(e2.dot(xp - o) / (0.5 * dx) + half), ti.i32)
                if i >= 0 and i < CRACK_CELLS and j >= 0 and j < CRACK_CELLS:
                    out = self.crack_mask[b, i, j]
        return out

    @ti.func
    def _update_side(self, p, b, row, dx):
        """CPIC's particle tag: a particle over the blade and within the band takes the side it
        is on when it arrives and keeps it while it stays (so it cannot tunnel through the
        blade); elsewhere it has none. The crack tag likewise: taken on entering the crack's
        zone (the blade's tag if it has one) and kept while the particle stays in the zone."""
        s = 0
        if self.fork_state[row, b, FS_ACTIVE] > 0:
            pl = self._fork_rot(b, row).transpose() @ (self.x[p] - self._fork_tip(b, row))
            if self._over_blade(pl) == 1 and ti.abs(pl[1]) < self.world[W_SIDE_BAND]:
                s = self.side[p]
                if s == 0:
                    s = 1 if pl[1] >= 0 else -1
        self.side[p] = s
        cs = 0
        if self._in_crack_zone(p, b, dx) == 1:
            cs = self.crack_side[p]
            if cs == 0:
                n0 = ti.Vector([self.crack_geo[b, CG_N + a] for a in ti.static(range(3))])
                nb = self._fork_rot(b, row) @ ti.Vector([0.0, 1.0, 0.0])
                if s != 0 and self.fork_state[row, b, FS_ACTIVE] > 0:
                    cs = s if n0.dot(nb) > 0 else -s  # the blade's tag, in the crack's normal
                else:
                    cs = 1 if self._crack_distance(b, self.x[p]) >= 0 else -1
        self.crack_side[p] = cs

    @ti.func
    def _across_crack(self, p, b, xg):
        """1 if the grid node at xg lies across particle p's crack plane from it."""
        out = 0
        cs = self.crack_side[p]
        if cs != 0:
            if self._crack_distance(b, xg) * ti.cast(cs, ti.f32) < 0:
                out = 1
        return out

    @ti.func
    def _other_side(self, xg, tip, Rm, s):
        """1 if the grid node at xg lies over the blade on the other side from side s."""
        pl = Rm.transpose() @ (xg - tip)
        out = 0
        if self._over_blade(pl) == 1:
            if (pl[1] >= 0 and s < 0) or (pl[1] < 0 and s > 0):
                out = 1
        return out

    @ti.func
    def _scatter(self, p, b, lane, origin, inv_dx, dx, q_scale, row, atomic: ti.template()):
        """P2G of particle p (of copy b) into momentum grid ``lane``: momentum m v + affine
        dpos and mass, in fixed-point counts; marks copy b's activity blocks it touches."""
        mass = self.mat_par[self.mat[p]][0] * self.vol[p]
        Xp = (self.x[p] - origin) * inv_dx
        base = ti.cast(Xp - 0.5, ti.i32)
        fx = Xp - base
        w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
        mv_q = mass * q_scale * self.v[p]
        aff_q = self.A[p] * q_scale
        m_q = mass * q_scale
        s = self.side[p]
        cracked = self.crack_side[p] != 0
        if s == 0 and not cracked:
            # The common case, unrolled: the blade and crack checks below are inlined once, in
            # a loop, because 27 inlined copies of them made the kernel take minutes to compile.
            for off in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                dpos = (off - fx) * dx
                weight = w[off[0]][0] * w[off[1]][1] * w[off[2]][2]
                mom = weight * (mv_q + aff_q @ dpos)
                q = ti.cast(ti.Vector([mom[0], mom[1], mom[2], weight * m_q]), ti.i64)
                I = base + off
                if ti.static(atomic):
                    self.grid_p[lane, I[0], I[1], I[2]] += q
                else:
                    self.grid_p[lane, I[0], I[1], I[2]] = self.grid_p[lane, I[0], I[1], I[2]] + q
        else:
            wm = ti.Matrix.rows(w)  # w[o][axis] as a matrix: indexed by the loop's offsets
            tip = ti.Vector([0.0, 0.0, 0.0])
            Rm = ti.Matrix.identity(ti.f32, 3)
            if s != 0:
                tip = self._fork_tip(b, row)
                Rm = self._fork_rot(b, row)
            for o0, o1, o2 in ti.ndrange(3, 3, 3):
                off = ti.Vector([o0, o1, o2])
                dpos = (off - fx) * dx
                weight = wm[o0, 0] * wm[o1, 1] * wm[o2, 2]
                mom = weight * (mv_q + aff_q @ dpos)
                q = ti.cast(ti.Vector([mom[0], mom[1], mom[2], weight * m_q]), ti.i64)
                I = base + off
                skip = 0
                if s != 0:  # a tagged particle writes nothing to nodes across the blade
                    skip = self._other_side(origin + I * dx, tip, Rm, s)
                spill = 0
                if cracked and skip == 0:  # across the crack it was cut along: the other field
                    spill = self._across_crack(p, b, origin + I * dx)
                if spill == 1:
                    self.grid_p2[b, I[0], I[1], I[2]] += q
                elif skip == 0:
                    if ti.static(atomic):
                        self.grid_p[lane, I[0], I[1], I[2]] += q
                    else:
                        self.grid_p[lane, I[0], I[1], I[2]] = self.grid_p[lane, I[0], I[1], I[2]] + q
        for c in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):  # the 3^3 stencil spans <= 2 blocks per axis
            Ib = (base + 2 * c) // BLOCK
            self.active[b, Ib[0], Ib[1], Ib[2]] = 1

    @ti.func
    def _grid_node(self, b, i, j, k, nx, ny, nz, origin, dx, dt, gravity, q_scale, row, skin):
        """One grid node: momentum -> velocity, gravity, crack contact, ground / plate / fork
        contact, walls; for each of its two fields."""
        g = ti.Vector([0, 0, 0, 0], ti.i64)
        for t in ti.static(range(self.parts)):  # the partial grids' exact integer sum
            gt = self.grid_p[b * self.parts + t, i, j, k]
            if (gt != 0).any():  # read once, then clear for the next P2G (saves a grid pass)
                self.grid_p[b * self.parts + t, i, j, k] = ti.Vector([0, 0, 0, 0], ti.i64)
                g += gt
        g2 = self.grid_p2[b, i, j, k]
        if (g2 != 0).any():
            self.grid_p2[b, i, j, k] = ti.Vector([0, 0, 0, 0], ti.i64)
        xg = origin + ti.Vector([i, j, k]) * dx
        v = ti.Vector([0.0, 0.0, 0.0])
        v2 = ti.Vector([0.0, 0.0, 0.0])
        m1 = ti.cast(g[3], ti.f32)
        m2 = ti.cast(g2[3], ti.f32)
        if g[3] > 0:
            v = ti.Vector([ti.cast(g[0], ti.f32), ti.cast(g[1], ti.f32), ti.cast(g[2], ti.f32)]) / m1 + dt * gravity
        if g2[3] > 0:
            v2 = ti.Vector([ti.cast(g2[0], ti.f32), ti.cast(g2[1], ti.f32), ti.cast(g2[2], ti.f32)]) / m2 + dt * gravity
        if g[3] > 0 and g2[3] > 0:
            # The crack's faces: where the two sides approach along its normal they move
            # together along it (frictionless, inelastic contact); apart, each is free.
            sig = 1.0 if self._crack_distance(b, xg) >= 0 else -1.0
            n = sig * ti.Vector([self.crack_geo[b, CG_N + a] for a in ti.static(range(3))])
            if (v - v2).dot(n) < 0:
                vcm = (m1 * v.dot(n) + m2 * v2.dot(n)) / (m1 + m2)
                v += (vcm - v.dot(n)) * n
                v2 += (vcm - v2.dot(n)) * n
        # one inlined copy of the contacts serves both fields (a loop, not two calls: the
        # kernel's compile time grows faster than its length)
        for f in range(2):
            vf, mf, has = v, m1, g[3] > 0
            if f == 1:
                vf, mf, has = v2, m2, g2[3] > 0
            if has:
                vf = self._node_bc(b, vf, mf, xg, i, j, k, nx, ny, nz, q_scale, row, skin)
                if f == 0:
                    v = vf
                else:
                    v2 = vf
        self.grid_v[b, i, j, k] = v
        self.grid_v2[b, i, j, k] = v2

    @ti.func
    def _node_bc(self, b, v_in, m_counts, xg, i, j, k, nx, ny, nz, q_scale, row, skin):
        """A node velocity (m/s) after the fork, the plate, the ground and the walls."""
        v = v_in
        if self.fork_state[row, b, FS_ACTIVE] > 0:
            tip = ti.Vector([self.fork_state[row, b, FS_POS + a] for a in ti.static(range(3))])
            d = xg - tip
            fskin = self.world[W_FORK_SKIN]
            Rm = ti.Matrix(
                [[self.fork_state[row, b, FS_ROT + 3 * r_ + c_] for c_ in ti.static(range(3))] for r_ in ti.static(range(3))]
            )
            pl = Rm.transpose() @ d  # node in the tip frame
            blo = ti.Vector([self.world[W_FORK_LO + a] for a in ti.static(range(3))]) - fskin
            bhi = ti.Vector([self.world[W_FORK_HI + a] for a in ti.static(range(3))]) + fskin
            if (pl > blo).all() and (pl < bhi).all():  # cheap rejection before the boxes
                phi = 1e9
                nl = ti.Vector([0.0, 0.0, 1.0])
                for bi in range(ti.cast(self.world[W_FORK_NBOX], ti.i32)):
                    bx = self.fork_box[bi]
                    pb, nb = _box_sdf(pl, ti.Vector([bx[0], bx[1], bx[2]]), ti.Vector([bx[3], bx[4], bx[5]]), bx[6], bx[7])
                    if pb < phi:
                        phi, nl = pb, nb
                if phi < fskin:
                    vel = ti.Vector([self.fork_state[row, b, FS_VEL + a] for a in ti.static(range(3))])
                    om = ti.Vector([self.fork_state[row, b, FS_OMEGA + a] for a in ti.static(range(3))])
                    v_obj = vel + om.cross(d)
                    # Without side-aware transfers, a blade moving along its own faces
                    # (cutting) pushes the food aside at its speed, as a wedge of 45 deg
                    # half-angle would: else nodes whose normals are perpendicular to the
                    # motion would let a thin blade pass through the food instead of
                    # splitting it. With them, the particle tags keep the sides apart and
                    # the blade need not shove the food.
                    n_w = Rm @ nl
                    speed = v_obj.norm()
                    vn_min = 0.0
                    if self.world[W_SIDE] == 0 and speed > 1e-6 and ti.abs(n_w.dot(v_obj)) < 0.5 * speed:
                        vn_min = speed
                    v_new = _coulomb(v, v_obj, n_w, self.fork_state[row, b, FS_MU], vn_min)
                    # impulse the node gives the fork = -(its momentum change), N s
                    imp = -(m_counts / q_scale) * (v_new - v)
                    so = ti.Vector([self.fork_state[row, b, FS_SENSOR + a] for a in ti.static(range(3))])
                    mom_arm = (xg - so).cross(imp)
                    wr = ti.Vector([imp[0], imp[1], imp[2], mom_arm[0], mom_arm[1], mom_arm[2]]) * WRENCH_SCALE
                    self.wrench[b] += ti.cast(wr, ti.i64)
                    v = v_new
        # The fork first, then the plate and the ground: the food between the fork and a
        # rigid surface must not be pressed through it (the fork feels it as a hard stop).
        if self.world[W_HAS_GROUND] > 0 and xg[2] < self.world[W_GROUND_Z] + skin:
            v = _coulomb(v, ti.Vector([0.0, 0.0, 0.0]), ti.Vector([0.0, 0.0, 1.0]), self.world[W_GROUND_MU], 0.0)
        pc = ti.Vector([self.world[W_PLATE_C], self.world[W_PLATE_C + 1], self.world[W_PLATE_C + 2]])
        if self.world[W_HAS_PLATE] > 0 and xg[2] - pc[2] < self.world[W_PLATE_RH] + skin:
            d = xg - pc
            r = ti.sqrt(d[0] * d[0] + d[1] * d[1])
            R, rw = self.world[W_PLATE_R], self.world[W_PLATE_RW]
            rh, th = self.world[W_PLATE_RH], self.world[W_PLATE_T]
            phi1, g1 = _box2_sdf(r, d[2], 0.0, -th / 2, R + rw, th / 2)
            phi2, g2 = _box2_sdf(r, d[2], R + rw / 2, (rh - th) / 2, rw / 2, (rh + th) / 2)
            phi, gr = phi1, g1
            if phi2 < phi1:
                phi, gr = phi2, g2
            if phi < skin:
                er = ti.Vector([1.0, 0.0])
                if r > 1e-9:
                    er = ti.Vector([d[0], d[1]]) / r
                n = ti.Vector([gr[0] * er[0], gr[0] * er[1], gr[1]])
                v = _coulomb(v, ti.Vector([0.0, 0.0, 0.0]), n.normalized(), self.world[W_PLATE_MU], 0.0)
        # domain walls are free-slip: no motion out of the domain
        I = ti.Vector([i, j, k])
        nI = ti.Vector([nx, ny, nz])
        for a in ti.static(range(3)):
            if (I[a] < WALL_CELLS and v[a] < 0) or (I[a] > nI[a] - 1 - WALL_CELLS and v[a] > 0):
                v[a] = 0.0
        if self.world[W_PLANE_STRAIN] > 0:
            v[1] = 0.0
        return v

    # -- the substep -------------------------------------------------------------------
    @ti.kernel
    def substep(
        self,
        n_particles: ti.i32,
        n_per_copy: ti.i32,
        nx: ti.i32,
        ny: ti.i32,
        nz: ti.i32,
        origin: ti.types.vector(3, ti.f32),
        dx: ti.f32,
        dt: ti.f32,
        gravity: ti.types.vector(3, ti.f32),
        q_scale: ti.f32,
        v_max: ti.f32,
        kinds: ti.template(),
        serial: ti.template(),
        row: ti.i32,
    ):
        # `kinds` is a bit mask of the constitutive models present (1 << kind): the models a
        # scene does not use are compiled out, so a fluid-only scene runs an mpm3d-lean kernel.
        # `serial` (CPU): scatter each copy in one thread without atomics (see the scatter).
        # `row` selects this substep's fork state within the uploaded chunk.
        inv_dx = 1.0 / dx
        I3 = ti.Matrix.identity(ti.f32, 3)
        # ---- P2G: constitutive update, then scatter momentum and mass -----------------
        side_aware = self.world[W_SIDE] > 0
        if side_aware:
            for b in range(self.batch):
                if self.live[b] != 0:
                    self._grow_crack(b, row, dx)
        for p in range(n_particles):
            b = p // n_per_copy
            if self.live[b] == 0:
                continue
            if side_aware:
                self._update_side(p, b, row, dx)
            mi = self.mat[p]
            kind = self.mat_kind[mi]
            par = self.mat_par[mi]
            vol = self.vol[p]
            mass = par[0] * vol
            Cp = self.C[p]
            tau = ti.Matrix.zero(ti.f32, 3, 3)  # Kirchhoff stress, Pa
            if ti.static(kinds & (1 << VISCOUS)):
                if kind == VISCOUS:
                    # weakly compressible Newtonian fluid: track J only (mpm3d), no SVD
                    J = self.Jp[p] * (1.0 + dt * Cp.trace())
                    self.Jp[p] = J
                    D = 0.5 * (Cp + Cp.transpose())
                    tau = par[1] * (J - 1.0) * J * I3 + 2.0 * par[2] * J * (D - D.trace() / 3.0 * I3)
            if ti.static(kinds & ~(1 << VISCOUS)):
                if kind != VISCOUS:
                    F = (I3 + dt * Cp) @ self.F[p]
                    U, sig, V = ti.svd(F)
                    s = ti.Vector([sig[0, 0], sig[1, 1], sig[2, 2]])  # principal stretches
                    mu, la = par[1], par[2]
                    hencky = 0  # 1: stress from Hencky strain, 0: fixed-corotated
                    if ti.static(kinds & (1 << VON_MISES)):
                        if kind == VON_MISES:
                            s = _von_mises(s, par)
                    if ti.static(kinds & (1 << SNOW)):
                        if kind == SNOW:
                            h = ti.min(5.0, ti.max(0.1, ti.exp(par[5] * (1.0 - self.Jp[p]))))
                            mu *= h
                            la *= h
                            s, jp = _snow(s, par, self.Jp[p])
                            self.Jp[p] = jp
                    if ti.static(kinds & (1 << DRUCKER_PRAGER)):
                        if kind == DRUCKER_PRAGER:
                            hencky = 1
                            s, jp = _drucker_prager(s, par, self.Jp[p])
                            self.Jp[p] = jp
                    if ti.static(kinds & (1 << VISCOPLASTIC)):
                        if kind == VISCOPLASTIC:
                            hencky = 1
                            s = _herschel_bulkley(s, par, dt)
                    Fn = U @ ti.Matrix([[s[0], 0, 0], [0, s[1], 0], [0, 0, s[2]]]) @ V.transpose()
                    self.F[p] = Fn
                    if hencky == 1:
                        le = ti.log(ti.max(ti.abs(s), 1e-4))
                        c = 2.0 * mu * le + la * le.sum()
                        tau = U @ ti.Matrix([[c[0], 0, 0], [0, c[1], 0], [0, 0, c[2]]]) @ U.transpose()
                    else:
                        J = s[0] * s[1] * s[2]
                        c = 2.0 * mu * (s - 1.0) * s
                        tau = U @ ti.Matrix([[c[0], 0, 0], [0, c[1], 0], [0, 0, c[2]]]) @ U.transpose()
                        tau += la * J * (J - 1.0) * I3
            self.A[p] = -dt * vol * 4.0 * inv_dx * inv_dx * tau + mass * Cp
        # Scatter. On a CPU each part of a copy's particles is scattered by one thread in
        # order into its own partial grid, with plain adds: 4 x 27 contended 64-bit atomics
        # per particle cost ~4x more than the whole rest of the substep. Elsewhere (GPU)
        # atomics are cheap.
        # Either way the sums are exact integers: the result does not depend on the order.
        if ti.static(serial):
            ti.loop_config(block_dim=1)  # one lane per task (the CPU default bundles 32)
            for lane in range(self.batch * self.parts):
                b, part = lane // self.parts, lane % self.parts
                if self.live[b] != 0:
                    p0 = b * n_per_copy + part * n_per_copy // self.parts
                    p1 = b * n_per_copy + (part + 1) * n_per_copy // self.parts
                    for p in range(p0, p1):
                        self._scatter(p, b, lane, origin, inv_dx, dx, q_scale, row, False)
        else:
            for p in range(n_particles):
                b = p // n_per_copy
                if self.live[b] != 0:
                    self._scatter(p, b, b * self.parts, origin, inv_dx, dx, q_scale, row, True)

        # ---- grid: momentum -> velocity, gravity, contacts, walls (active blocks only) --
        skin = self.world[W_SKIN]
        for b, bi, bj, bk in ti.ndrange(self.batch, (nx + BLOCK - 1) // BLOCK, (ny + BLOCK - 1) // BLOCK,
                                        (nz + BLOCK - 1) // BLOCK):
            if self.active[b, bi, bj, bk] != 0:
                self.active[b, bi, bj, bk] = 0
                for l in range(BLOCK * BLOCK * BLOCK):
                    i = bi * BLOCK + l // (BLOCK * BLOCK)
                    j = bj * BLOCK + (l // BLOCK) % BLOCK
                    k = bk * BLOCK + l % BLOCK
                    if i < nx and j < ny and k < nz:
                        self._grid_node(b, i, j, k, nx, ny, nz, origin, dx, dt, gravity, q_scale, row, skin)

        # ---- G2P: gather velocity and affine field, advect ----------------------------
        lo = origin + 1.0 * dx
        hi = origin + (ti.Vector([nx, ny, nz]) - 2.0) * dx
        for p in range(n_particles):
            b = p // n_per_copy
            if self.live[b] == 0:
                continue
            Xp = (self.x[p] - origin) * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector([0.0, 0.0, 0.0])
            new_C = ti.Matrix.zero(ti.f32, 3, 3)
            s = self.side[p]
            cracked = self.crack_side[p] != 0
            tip = ti.Vector([0.0, 0.0, 0.0])
            Rm = ti.Matrix.identity(ti.f32, 3)
            vel = ti.Vector([0.0, 0.0, 0.0])
            om = ti.Vector([0.0, 0.0, 0.0])
            n_w = ti.Vector([0.0, 0.0, 1.0])
            v_proj = ti.Vector([0.0, 0.0, 0.0])
            if s != 0:
                tip = self._fork_tip(b, row)
                Rm = self._fork_rot(b, row)
                vel = self._fork_vel(b, row)
                om = self._fork_omega(b, row)
                n_w = Rm @ ti.Vector([0.0, ti.cast(s, ti.f32), 0.0])
                # for nodes across the blade: the particle's own velocity against the blade
                v_proj = _coulomb(self.v[p], vel + om.cross(self.x[p] - tip), n_w, self.fork_state[row, b, FS_MU], 0.0)
            across = 0.0  # weight of the nodes across the blade
            if s == 0 and not cracked:  # the common case, unrolled (see the scatter)
                for off in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                    dpos = (off - fx) * dx
                    weight = w[off[0]][0] * w[off[1]][1] * w[off[2]][2]
                    I = base + off
                    gv = self.grid_v[b, I[0], I[1], I[2]]
                    new_v += weight * gv
                    new_C += weight * gv.outer_product(dpos)
            else:
                wm = ti.Matrix.rows(w)
                for o0, o1, o2 in ti.ndrange(3, 3, 3):
                    off = ti.Vector([o0, o1, o2])
                    dpos = (off - fx) * dx
                    weight = wm[o0, 0] * wm[o1, 1] * wm[o2, 2]
                    I = base + off
                    other = 0
                    if s != 0:
                        other = self._other_side(origin + I * dx, tip, Rm, s)
                    if other == 1:
                        new_v += weight * v_proj
                        across += weight
                    elif cracked and self._across_crack(p, b, origin + I * dx) == 1:
                        gv2 = self.grid_v2[b, I[0], I[1], I[2]]  # across a crack: its own side's field
                        new_v += weight * gv2
                        new_C += weight * gv2.outer_product(dpos)
                    else:
                        gv = self.grid_v[b, I[0], I[1], I[2]]
                        new_v += weight * gv
                        new_C += weight * gv.outer_product(dpos)
            new_C *= 4.0 * inv_dx * inv_dx
            if self.world[W_PLANE_STRAIN] > 0:
                # the slab's faces see empty nodes along y: no shear across them either
                new_v[1] = 0.0
                for a in ti.static(range(3)):
                    new_C[1, a] = 0.0
                    new_C[a, 1] = 0.0
            if across > 0:
                new_C = ti.Matrix.zero(ti.f32, 3, 3)  # no affine field through the blade (CPIC)
            xn = self.x[p] + dt * new_v
            if s != 0:
                # No tunnelling: a tagged particle found inside the blade or beyond it is put
                # back on its face, moving with the blade along the normal at most.
                tip1 = tip + dt * vel
                pl = Rm.transpose() @ (xn - tip1)
                half = self.world[W_BLADE_HI + 1]
                sf = ti.cast(s, ti.f32)
                dv = across * (v_proj - self.v[p])  # what the blade gave the particle, m/s
                if self._over_blade(pl) == 1 and sf * pl[1] < half:
                    pl[1] = sf * half
                    xn = tip1 + Rm @ pl
                    vn = (new_v - vel - om.cross(xn - tip1)).dot(n_w)
                    if vn < 0:
                        new_v -= vn * n_w
                        dv -= vn * n_w
                # its reaction is the fork's: impulse and moment about the sensor origin, N s
                mass = self.mat_par[self.mat[p]][0] * self.vol[p]
                imp = -mass * dv
                so = ti.Vector([self.fork_state[row, b, FS_SENSOR + a] for a in ti.static(range(3))])
                arm = (self.x[p] - so).cross(imp)
                wr = ti.Vector([imp[0], imp[1], imp[2], arm[0], arm[1], arm[2]]) * WRENCH_SCALE
                self.wrench[b] += ti.cast(wr, ti.i64)
            speed = new_v.norm()
            if not (speed < v_max):  # also catches NaN
                reason = 2
                if not (speed == speed) or speed > 3e38:
                    reason = 1
                if ti.atomic_min(self.bad[0], p) > p:
                    self.bad_reason[0] = reason
            if (xn < lo).any() or (xn > hi).any():
                if ti.atomic_min(self.bad[0], p) > p:
                    self.bad_reason[0] = 3
                xn = ti.min(ti.max(xn, lo), hi)
            self.v[p] = new_v
            self.C[p] = new_C
            self.x[p] = xn

    # -- uploads -----------------------------------------------------------------------
    @ti.kernel
    def init_particles(self, n: ti.i32):
        for p in range(n):
            self.v[p] = ti.Vector([0.0, 0.0, 0.0])
            self.C[p] = ti.Matrix.zero(ti.f32, 3, 3)
            self.F[p] = ti.Matrix.identity(ti.f32, 3)
            self.Jp[p] = 1.0
            self.side[p] = 0
            self.crack_side[p] = 0
            if self.mat_kind[self.mat[p]] == DRUCKER_PRAGER:
                self.Jp[p] = 0.0
        for b, k in self.crack_geo:
            self.crack_geo[b, k] = 0.0
        for b, i, j in self.crack_mask:
            self.crack_mask[b, i, j] = 0

    @ti.kernel
    def clear_grid(self, n_live: ti.i32):
        for b in range(self.batch):
            self.live[b] = ti.select(b < n_live, 1, 0)
        for I in ti.grouped(self.grid_p):
            self.grid_p[I] = ti.Vector([0, 0, 0, 0], ti.i64)
        for I in ti.grouped(self.active):
            self.active[I] = 0

    @ti.kernel
    def reset_wrench(self):
        for b in range(self.batch):
            self.wrench[b] = ti.Vector([0, 0, 0, 0, 0, 0], ti.i64)


# -- in-process pool ----------------------------------------------------------------------
# Building a fresh Engine costs a kernel compilation (or an offline-cache load, ~1-2 s on a
# CPU). Engines of scenes that were garbage collected are kept here and reused by a new
# scene with the same bucket sizes.
_POOL: dict[tuple, list[Engine]] = defaultdict(list)


def acquire(owner: object, capacity: int, grid: tuple[int, int, int], batch: int, parts: int = 1) -> Engine:
    """An engine with these bucket sizes for ``owner``; returned to the pool when owner dies."""
    key = (capacity, tuple(grid), batch, parts)
    eng = _POOL[key].pop() if _POOL[key] else Engine(capacity, grid, batch, parts)
    weakref.finalize(owner, _POOL[key].append, eng)
    return eng
