"""A simulation scene: food particles, ground, plate and fork, run in K batched copies.

Build it with ``add_*`` calls, then :meth:`Scene.run`. The first run builds the engine: the
Taichi runtime is initialised if needed (see :mod:`mpm.runtime`), fields are sized for this
scene, and the time step is fixed. Particles cannot be added after that; the ground, plate
and fork can.

Frames: the scene frame is z-up, SI units. A plate added with ``center=(cx, cy, cz)`` puts the
plate frame's origin there, and a fork plan's tip poses (plate frame) are played relative to
that origin.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills import Plate, SkillPlan

from . import engine as E
from . import runtime
from .errors import MaterialError, SceneError, SimulationDiverged
from .foods import FoodPreset
from .geometry import ForkShape, PlateShape
from .materials import Material, is_material
from .plate_press import press_to_plate
from .sensor import ForkDriver, Wrench, fork_state_row


@dataclass(frozen=True)
class Body:
    """Handle of a group of particles added together.

    Attributes:
        index: order in which the body was added.
        name: a label (the material's or food's name unless given).
        start: index of its first particle within a copy.
        count: number of particles.
    """

    index: int
    name: str
    start: int
    count: int

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.count)


_REASONS = {1: "became NaN or infinite", 2: "moved faster than dx/dt (CFL)", 3: "left the domain"}


class Scene:
    """An MLS-MPM scene.

    Args:
        lower, upper: (3,) corners of the simulation domain, m; the walls are free-slip.
        dx: grid spacing, m.
        arch: "auto" (CUDA, Vulkan, else CPU), "cpu", "cuda" or "vulkan".
        seed: seed of the particle sampling jitter (same seed, same particles).
        dt: substep length, s; None chooses it from the CFL condition.
        gravity: (3,) m/s^2.
        cfl: CFL number for the automatic dt (fraction of a cell per substep at wave speed).
        batch: number of copies K simulated together (see :meth:`add_fork`).
        expected_speed_m_s: material speed the automatic dt allows for on top of the wave
            speed (the fork's plan speed is added when the fork is known at build).
        contact_skin: distance from the ground or plate within which grid nodes feel it, m;
            None -> 0.5 dx.
        fork_skin: the same for the fork, m; None -> dx, so that tines thinner than a cell
            still have grid nodes on both sides of them (a cut separates the food).
        side_aware_fork: side-aware fork transfers (CPIC, Hu et al. 2018): a particle near the
            fork's blade keeps the side it came from while it stays near, writes nothing to
            grid nodes across the blade and reads, in their place, its own velocity projected
            against the blade (with Coulomb friction), and cannot tunnel through it. Where a
            stroke into the plate (a cut: ``Phase.plate_press_m`` set) moved the blade along its
            faces, the area it swept stays a crack after the blade has gone: food near it on
            either side moves in its own grid velocity field (multi-field MPM), the two meeting
            only in contact, so the crack stays open without gluing or pushing. Without it food
            on both sides of a blade thinner than a cell shares grid velocities, and a cut closes
            again behind the blade.
        plane_strain: a 2-D experiment in the x-z plane (plane strain along y): no velocity
            along y and no variation along it, so a slab one cell thick behaves as an infinitely
            long one (the domain's y walls would otherwise let a thin slab spread by a cell on
            each side). For checks against 2-D experiments; food scenes leave it off.
    """

    def __init__(
        self,
        lower: Sequence[float] | np.ndarray,
        upper: Sequence[float] | np.ndarray,
        dx: float = 0.004,
        arch: str = "auto",
        seed: int = 0,
        dt: float | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        cfl: float = 0.4,
        batch: int = 1,
        expected_speed_m_s: float = 0.5,
        contact_skin: float | None = None,
        fork_skin: float | None = None,
        side_aware_fork: bool = True,
        plane_strain: bool = False,
    ):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        if self.lower.shape != (3,) or self.upper.shape != (3,) or np.any(self.upper <= self.lower):
            raise SceneError(f"lower {tuple(lower)} and upper {tuple(upper)} must be (3,) with upper > lower")
        if not (dx > 0 and math.isfinite(dx)):
            raise SceneError(f"dx = {dx!r} must be > 0 m")
        self.dx = float(dx)
        self.n_nodes = tuple(int(math.ceil((self.upper[a] - self.lower[a]) / dx - 1e-9)) + 1 for a in range(3))
        if min(self.n_nodes) < 2 * E.WALL_CELLS + 3:
            raise SceneError(f"domain is {self.n_nodes} nodes; each side needs >= {2 * E.WALL_CELLS + 3} (dx = {dx} m)")
        if arch not in runtime.ARCHES:
            raise SceneError(f"arch = {arch!r}; allowed: {', '.join(runtime.ARCHES)}")
        if batch < 1:
            raise SceneError(f"batch = {batch} must be >= 1")
        if dt is not None and not (dt > 0 and math.isfinite(dt)):
            raise SceneError(f"dt = {dt!r} must be > 0 s")
        if not 0 < cfl <= 1:
            raise SceneError(f"cfl = {cfl!r} must lie in (0, 1]")
        self.arch_requested = arch
        self.seed = int(seed)
        self.gravity = np.asarray(gravity, dtype=float)
        self.cfl = float(cfl)
        self.batch = int(batch)
        self.expected_speed_m_s = float(expected_speed_m_s)
        self.contact_skin = 0.5 * self.dx if contact_skin is None else float(contact_skin)
        self._dt_given = dt
        self._rng = np.random.default_rng(self.seed)
        self._materials: list[Material] = []
        self._x: list[np.ndarray] = []
        self._vol: list[np.ndarray] = []
        self._mat: list[np.ndarray] = []
        self._color: list[np.ndarray] = []
        self._v0: list[np.ndarray] = []
        self.bodies: list[Body] = []
        self._n = 0
        self._world = np.zeros(E.WORLD, dtype=np.float32)
        self._world[E.W_SKIN] = self.contact_skin
        self.fork_skin = self.dx if fork_skin is None else float(fork_skin)
        self._world[E.W_FORK_SKIN] = self.fork_skin
        self.plane_strain = bool(plane_strain)
        self._world[E.W_PLANE_STRAIN] = 1.0 if self.plane_strain else 0.0
        self.side_aware_fork = bool(side_aware_fork)
        # The band of tagged particles: a quadratic B-spline stencil reaches 1.5 cells, so a
        # particle farther than that from the blade has no node across it.
        self._world[E.W_SIDE_BAND] = 2.0 * self.dx
        self.plate: PlateShape | None = None
        self.fork_shape = ForkShape()
        self._fork_friction = 0.3
        self._drivers: list[ForkDriver | None] = [None] * self.batch
        self._live = [True] * self.batch
        self._ft_period = 0.002
        self._plate_offset = np.zeros(3)
        self._eng: E.Engine | None = None
        self._dt: float | None = None
        self.substep_count = 0
        self.arch: str | None = None
        self._samples: list[list[tuple]] = [[] for _ in range(self.batch)]
        self._last_sample_t = 0.0
        self._next_sample_t = 0.0

    # -- building -----------------------------------------------------------------------
    def _material_index(self, material: Material) -> int:
        if not is_material(material):
            raise MaterialError(f"{material!r} is not an mpm.materials model")
        for i, m in enumerate(self._materials):
            if m == material:
                return i
        if len(self._materials) >= E.MAX_MATERIALS:
            raise SceneError(f"a scene holds at most {E.MAX_MATERIALS} distinct materials")
        self._materials.append(material)
        return len(self._materials) - 1

    def _check_unbuilt(self, what: str) -> None:
        if self._eng is not None:
            raise SceneError(f"{what}: particles cannot be added after the scene was built (first run)")

    def add_particles(
        self,
        material: Material,
        positions: np.ndarray,
        particle_volume_m3: float | np.ndarray | None = None,
        color: Sequence[float] | np.ndarray = (0.8, 0.8, 0.8),
        velocity: Sequence[float] = (0.0, 0.0, 0.0),
        name: str | None = None,
        materials: Sequence[Material] | None = None,
        material_index: np.ndarray | None = None,
    ) -> Body:
        """Add particles at given positions (e.g. sampled from a mesh).

        Args:
            material: the constitutive model of every particle (unless ``materials`` is given).
            positions: (N, 3) m, inside the domain.
            particle_volume_m3: rest volume per particle, scalar or (N,), m^3;
                None -> (dx / 2)^3 (eight particles per cell, as Taichi's examples).
            color: (3,) or (N, 3) RGB in [0, 1] for rendering.
            velocity: (3,) initial velocity, m/s.
            name: label of the body.
            materials, material_index: for composites, a list of models and (N,) indices into it.
        Returns:
            The body handle.
        """
        self._check_unbuilt("add_particles")
        x = np.asarray(positions, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0:
            raise SceneError(f"positions must have shape (N, 3) with N > 0, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise SceneError("positions contain NaN or inf")
        lo = self.lower + (1 + E.WALL_CELLS) * self.dx
        hi = self.upper - (1 + E.WALL_CELLS) * self.dx
        out = np.any((x < lo) | (x > hi), axis=1)
        if out.any():
            raise SceneError(
                f"{int(out.sum())} of {len(x)} particles lie outside the usable domain "
                f"{tuple(round(float(v), 5) for v in lo)} .. {tuple(round(float(v), 5) for v in hi)} m (the domain minus {1 + E.WALL_CELLS} cells of wall)"
            )
        n = x.shape[0]
        vol = (self.dx / 2) ** 3 if particle_volume_m3 is None else particle_volume_m3
        vol = np.broadcast_to(np.asarray(vol, dtype=float), (n,)).copy()
        if np.any(vol <= 0):
            raise SceneError("particle_volume_m3 must be > 0")
        if materials is not None:
            idx = np.asarray(material_index, dtype=int)
            table = np.array([self._material_index(m) for m in materials])
            mat = table[idx]
        else:
            mat = np.full(n, self._material_index(material))
        col = np.broadcast_to(np.asarray(color, dtype=float), (n, 3)).copy()
        body = Body(len(self.bodies), str(name or getattr(material, "name", None) or "body"), self._n, n)
        self._x.append(x)
        self._vol.append(vol)
        self._mat.append(mat)
        self._color.append(col)
        self._v0.append(np.broadcast_to(np.asarray(velocity, dtype=float), (n, 3)).copy())
        self.bodies.append(body)
        self._n += n
        return body

    def sample_box(self, lower: Sequence[float], upper: Sequence[float], particles_per_cell: float = 8.0) -> tuple[np.ndarray, float]:
        """Jittered lattice points filling a box, and the volume each represents.

        Returns:
            positions (N, 3) m, and the particle volume, m^3 (box volume / N).
        """
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if np.any(hi <= lo):
            raise SceneError(f"box lower {tuple(lower)} must be below upper {tuple(upper)}")
        if not particles_per_cell > 0:
            raise SceneError(f"particles_per_cell = {particles_per_cell} must be > 0")
        spacing = self.dx / particles_per_cell ** (1.0 / 3.0)
        counts = np.maximum(1, np.round((hi - lo) / spacing).astype(int))
        step = (hi - lo) / counts
        g = np.stack(np.meshgrid(*[np.arange(c) + 0.5 for c in counts], indexing="ij"), -1).reshape(-1, 3)
        jitter = self._rng.uniform(-0.25, 0.25, size=g.shape)  # breaks lattice artefacts
        x = lo + (g + jitter) * step
        return x, float(np.prod(hi - lo) / len(x))

    def add_box(
        self,
        material: Material,
        lower: Sequence[float],
        upper: Sequence[float],
        particles_per_cell: float = 8.0,
        color: Sequence[float] = (0.8, 0.8, 0.8),
        velocity: Sequence[float] = (0.0, 0.0, 0.0),
        name: str | None = None,
    ) -> Body:
        """Fill the box [lower, upper] (m) with particles of one material; returns the body."""
        x, vol = self.sample_box(lower, upper, particles_per_cell)
        return self.add_particles(material, x, vol, color, velocity, name)

    def add_food(
        self,
        food: FoodPreset,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        positions: np.ndarray | None = None,
        particles_per_cell: float | None = None,
        particle_volume_m3: float | None = None,
    ) -> Body:
        """Add a food preset as a box or at given positions (adaptive particle density).

        Composite foods assign each particle a component at random (seeded) by volume fraction.
        """
        if positions is None:
            if lower is None or upper is None:
                raise SceneError("add_food needs lower and upper, or positions")
            ppc = food.particles_per_cell if particles_per_cell is None else particles_per_cell
            positions, particle_volume_m3 = self.sample_box(lower, upper, ppc)
        n = len(positions)
        mats = [c.material for c in food.components]
        frac = np.array([c.fraction for c in food.components])
        idx = self._rng.choice(len(mats), size=n, p=frac / frac.sum()) if len(mats) > 1 else np.zeros(n, int)
        colors = np.array([c.color for c in food.components])[idx]
        return self.add_particles(mats[0], positions, particle_volume_m3, colors, name=food.name,
                                  materials=mats, material_index=idx)

    def add_ground(self, z: float = 0.0, friction: float = 0.5) -> None:
        """A flat floor at height z (m) with Coulomb friction coefficient (> 10: sticky)."""
        if not friction >= 0:
            raise SceneError(f"ground friction = {friction} must be >= 0")
        self._world[E.W_GROUND_Z] = z
        self._world[E.W_GROUND_MU] = friction
        self._world[E.W_HAS_GROUND] = 1.0
        self._push_world()

    def add_plate(
        self,
        plate: Plate | None = None,
        friction: float = 0.5,
        center: Sequence[float] = (0.0, 0.0, 0.0),
        rim_width_m: float = 0.008,
        thickness_m: float = 0.004,
    ) -> PlateShape:
        """A dish with a rim (SDF) whose top surface centre is at ``center`` (m).

        The plate frame of fork plans is placed at ``center``.
        """
        plate = plate or Plate()
        if not friction >= 0:
            raise SceneError(f"plate friction = {friction} must be >= 0")
        cx, cy, cz = (float(c) for c in center)
        shape = PlateShape(plate, rim_width_m, thickness_m, (cx, cy, cz))
        self.plate = shape
        self._plate_offset = np.asarray(center, dtype=float)
        w = self._world
        w[E.W_PLATE_C:E.W_PLATE_C + 3] = center
        w[E.W_PLATE_R], w[E.W_PLATE_RW] = plate.radius_m, rim_width_m
        w[E.W_PLATE_RH], w[E.W_PLATE_T] = plate.rim_height_m, thickness_m
        w[E.W_PLATE_MU], w[E.W_HAS_PLATE] = friction, 1.0
        self._push_world()
        return shape

    def add_fork(
        self,
        plan: SkillPlan | Sequence[SkillPlan],
        friction: float = 0.3,
        ft_rate_hz: float = 500.0,
        shape: ForkShape | None = None,
        start_s: float | None = None,
    ) -> None:
        """Drive the fork SDF with a plan (or one plan per copy) from ``start_s`` (now if None).

        Args:
            plan: one SkillPlan for every copy, or a sequence of ``batch`` plans.
            friction: food-fork Coulomb coefficient.
            ft_rate_hz: sampling rate of the simulated F/T sensor, Hz: a sample is taken at
                the end of the first substep at or after each multiple of 1 / ft_rate_hz
                (so at most one per substep) and holds the mean wrench since the last one.
            shape: fork geometry (default: FLAIR fork, four tines and a neck).

        A phase with ``plate_press_m`` set (a cut's stroke into a compliant plate) is played
        deeper than planned, until the blade's whole lower edge reaches the plate surface
        (:func:`mpm.plate_press.press_to_plate`).
        """
        plans = [plan] * self.batch if isinstance(plan, SkillPlan) else list(plan)
        if len(plans) != self.batch or not all(isinstance(p, SkillPlan) for p in plans):
            raise SceneError(f"add_fork needs one SkillPlan or {self.batch} of them (batch = {self.batch})")
        if shape is not None:
            self.fork_shape = shape
        # A stroke into the (compliant) plate goes on until the blade's whole edge is down.
        plans = [press_to_plate(p, self.fork_shape) for p in plans]
        if not ft_rate_hz > 0:
            raise SceneError(f"ft_rate_hz = {ft_rate_hz} must be > 0")
        if len(self.fork_shape.boxes) > E.MAX_FORK_BOXES:
            raise SceneError(f"a fork shape has at most {E.MAX_FORK_BOXES} boxes")
        self._fork_friction = float(friction)
        self._ft_period = 1.0 / ft_rate_hz
        t0 = self.time if start_s is None else float(start_s)
        self._drivers = [ForkDriver(p, t0, self._plate_offset) for p in plans]
        self._samples = [[] for _ in range(self.batch)]
        self._last_sample_t = self.time
        self._next_sample_t = self.time + self._ft_period
        self._world[E.W_FORK_R] = self.fork_shape.bounding_radius_m()
        bounds = [b.bounds() for b in self.fork_shape.boxes]
        self._world[E.W_FORK_LO:E.W_FORK_LO + 3] = np.min([lo for lo, _ in bounds], axis=0)
        self._world[E.W_FORK_HI:E.W_FORK_HI + 3] = np.max([hi for _, hi in bounds], axis=0)
        self._world[E.W_FORK_NBOX] = len(self.fork_shape.boxes)
        blo, bhi = self.fork_shape.blade_bounds()
        self._world[E.W_BLADE_LO:E.W_BLADE_LO + 3] = blo
        self._world[E.W_BLADE_HI:E.W_BLADE_HI + 3] = bhi
        self._world[E.W_BLADE_OUTLINE:E.W_BLADE_OUTLINE + 9] = self.fork_shape.blade_stations().ravel()
        self._world[E.W_SIDE] = 1.0 if self.side_aware_fork else 0.0
        if self._eng is not None:
            self._push_world()
            self._eng.reset_wrench()

    # -- engine -------------------------------------------------------------------------
    @property
    def n_particles(self) -> int:
        """Particles per copy."""
        return self._n

    @property
    def materials(self) -> tuple[Material, ...]:
        return tuple(self._materials)

    def _plan_speed(self) -> float:
        v = 0.0
        for d in self._drivers:
            if d is None:
                continue
            s = d.plan.stacked()
            if len(s["t_s"]) > 1:
                dv = np.linalg.norm(np.diff(s["tip_pos_m"], axis=0), axis=1) / np.diff(s["t_s"])
                v = max(v, float(dv.max()))
        return v

    def _choose_dt(self) -> float:
        if self._dt_given is not None:
            return float(self._dt_given)
        c = max(m.wave_speed_m_s() for m in self._materials)
        fall = math.sqrt(2 * float(np.linalg.norm(self.gravity)) * float(self.upper[2] - self.lower[2]))
        v = max(self.expected_speed_m_s, self._plan_speed(), fall)
        dt = self.cfl * self.dx / (c + v)
        visc = min(m.viscous_dt_s(self.dx) for m in self._materials)
        return float(min(dt, visc))

    def build(self) -> None:
        """Allocate fields and upload particles (done by the first run)."""
        if self._eng is not None:
            return
        if self._n == 0:
            raise SceneError("the scene has no particles: add_box / add_particles / add_food first")
        rt = runtime.ensure(self.arch_requested)
        self.arch = rt.arch
        self._dt = self._choose_dt()
        n_all = self._n * self.batch
        cap = E.bucket(n_all)
        grid = tuple(E.grid_bucket(n) for n in self.n_nodes)
        parts = rt.cpu_threads if rt.arch == "cpu" else 1  # see engine.Engine's `parts`
        # copies in buckets too (1, 2, 4, 8, ...): the extra ones stay frozen and cost nothing
        eng = E.acquire(self, cap, grid, E.batch_bucket(self.batch), parts)  # type: ignore[arg-type]
        x = np.zeros((cap, 3), np.float32)
        vol = np.zeros(cap, np.float32)
        mat = np.zeros(cap, np.int32)
        v0 = np.zeros((cap, 3), np.float32)
        x1, vol1, mat1 = np.concatenate(self._x), np.concatenate(self._vol), np.concatenate(self._mat)
        for c in range(self.batch):
            s = slice(c * self._n, (c + 1) * self._n)
            x[s], vol[s], mat[s] = x1, vol1, mat1
        kinds = np.zeros(E.MAX_MATERIALS, np.int32)
        pars = np.zeros((E.MAX_MATERIALS, 8), np.float32)
        for i, m in enumerate(self._materials):
            kinds[i] = m.kind
            pars[i] = m.row()
        eng.x.from_numpy(x)
        eng.vol.from_numpy(vol)
        eng.mat.from_numpy(mat)
        eng.mat_kind.from_numpy(kinds)
        eng.mat_par.from_numpy(pars)
        boxes = np.zeros((E.MAX_FORK_BOXES, 8), np.float32)
        for i, b in enumerate(self.fork_shape.boxes):
            boxes[i, :3], boxes[i, 3:6], boxes[i, 6], boxes[i, 7] = b.center_m, b.half_m, b.angle_y_rad, b.radius_m
        eng.fork_box.from_numpy(boxes)
        eng.fork_state.from_numpy(np.zeros((E.FORK_CHUNK, eng.batch, E.FORK_STATE), np.float32))
        eng.bad.fill(E.NO_BAD)
        eng.reset_wrench()
        eng.clear_grid(self.batch)
        for c, alive in enumerate(self._live):
            if not alive:
                eng.live[c] = 0
        eng.init_particles(n_all)
        v1 = np.concatenate(self._v0)
        if np.any(v1 != 0):
            for c in range(self.batch):
                v0[c * self._n:(c + 1) * self._n] = v1
            eng.v.from_numpy(v0)
        # fixed point: a mean particle's mass at 1 m/s is 2^30 counts
        self._q_scale = float(2**E.Q_BITS / np.mean(vol1 * np.array([self._materials[i].density for i in mat1])))
        self._kinds = E.kinds_mask({m.kind for m in self._materials})  # compiled-in models
        self._eng = eng
        self._push_world()

    def _push_world(self) -> None:
        if self._eng is not None:
            self._eng.world.from_numpy(self._world)

    @property
    def dt(self) -> float:
        """Substep length, s (chosen at build; building happens on first access)."""
        if self._dt is None:
            self.build()
        return float(self._dt)  # type: ignore[arg-type]

    @property
    def time(self) -> float:
        """Scene time, s (= substep_count x dt)."""
        return self.substep_count * self._dt if self._dt is not None else 0.0

    def _fork_rows(self, t: float) -> np.ndarray:
        rows = np.zeros((self._eng.batch, E.FORK_STATE), np.float32)  # type: ignore[union-attr]
        for c, d in enumerate(self._drivers):
            if d is not None and self._live[c]:
                pose, v, w = d.motion(t, self._dt)  # type: ignore[arg-type]
                # A stroke into the plate (a cut's) is the only motion that leaves a crack.
                cutting = d.plan.phases[d.phase_index(t)].plate_press_m is not None
                rows[c] = fork_state_row(pose, v, w, self._fork_friction, True, cutting)
        return rows

    def _sample_ft(self, t: float) -> None:
        imp = self._eng.wrench.to_numpy().astype(np.float64) / E.WRENCH_SCALE  # type: ignore[union-attr]
        self._eng.reset_wrench()  # type: ignore[union-attr]
        span = t - self._last_sample_t
        self._last_sample_t = t
        for c, d in enumerate(self._drivers):
            if d is None or not self._live[c]:
                continue
            f_w, m_w = imp[c, :3] / span, imp[c, 3:] / span
            Rs = d.pose(t).sensor_T[:3, :3]
            k = d.phase_index(t)
            self._samples[c].append((t, Rs.T @ f_w, Rs.T @ m_w, f_w, k))
            d.check(t, float(np.linalg.norm(f_w)))

    def step(self, n: int = 1) -> None:
        """Advance n substeps."""
        self.build()
        eng = self._eng
        assert eng is not None and self._dt is not None
        dt = self._dt
        has_fork = any(d is not None for d in self._drivers)
        args = (
            self._n * self.batch, self._n, *self.n_nodes,
            self.lower.astype(np.float32).tolist(), self.dx, dt,
            self.gravity.astype(np.float32).tolist(), self._q_scale, self.dx / dt,
            self._kinds, self.arch == "cpu",
        )
        left = int(n)
        while left > 0:
            # Fork states are uploaded a chunk at a time; a chunk ends at the next F/T sample,
            # where the stop logic may re-base the plan.
            m = min(left, E.FORK_CHUNK)
            if has_fork:
                m = max(1, min(m, int(math.ceil((self._next_sample_t - self.time) / dt - 1e-9))))
                rows = np.zeros((E.FORK_CHUNK, eng.batch, E.FORK_STATE), np.float32)
                for j in range(m):
                    rows[j] = self._fork_rows((self.substep_count + j) * dt)
                eng.fork_state.from_numpy(rows)
            for j in range(m):
                eng.substep(*args, j)
                self.substep_count += 1
                if self.substep_count % 64 == 0:
                    self._check_diverged()
            left -= m
            t1 = self.time
            if has_fork and t1 >= self._next_sample_t - 1e-12:
                self._sample_ft(t1)
                while self._next_sample_t <= t1 + 1e-12:  # keep the mean rate = ft_rate_hz
                    self._next_sample_t += self._ft_period
        self._check_diverged()

    def run(self, seconds: float) -> None:
        """Advance by ``seconds`` rounded up to whole substeps (scene.time grows by n dt)."""
        if not seconds >= 0:
            raise SceneError(f"run(seconds = {seconds}) needs seconds >= 0")
        n = int(math.ceil(seconds / self.dt - 1e-9))
        self.step(n)

    def _check_diverged(self) -> None:
        eng = self._eng
        assert eng is not None
        bad = int(eng.bad[0])
        if bad == E.NO_BAD:
            return
        copy, p = divmod(bad, self._n)
        mat = self._materials[int(np.concatenate(self._mat)[p])]
        reason = _REASONS.get(int(eng.bad_reason[0]), "diverged")
        eng.bad.fill(E.NO_BAD)
        raise SimulationDiverged(self.time, mat.name, p, copy, reason)

    # -- results --------------------------------------------------------------------------
    def _copy_slice(self, copy: int) -> slice:
        if not 0 <= copy < self.batch:
            raise SceneError(f"copy = {copy} is outside 0 .. {self.batch - 1}")
        return slice(copy * self._n, (copy + 1) * self._n)

    def positions(self, body: Body | None = None, copy: int = 0) -> np.ndarray:
        """(N, 3) particle positions, m (float64); all particles of the copy if body is None."""
        if self._eng is None:
            x = np.concatenate(self._x)
        else:
            x = self._eng.x.to_numpy()[self._copy_slice(copy)].astype(np.float64)
        return x if body is None else x[body.slice]

    def velocities(self, body: Body | None = None, copy: int = 0) -> np.ndarray:
        """(N, 3) particle velocities, m/s."""
        self.build()
        v = self._eng.v.to_numpy()[self._copy_slice(copy)].astype(np.float64)  # type: ignore[union-attr]
        return v if body is None else v[body.slice]

    def plastic_state(self, body: Body | None = None, copy: int = 0) -> np.ndarray:
        """(N,) per-particle scalar state: fluid J, snow plastic J_p, sand log-volume correction."""
        self.build()
        j = self._eng.Jp.to_numpy()[self._copy_slice(copy)].astype(np.float64)  # type: ignore[union-attr]
        return j if body is None else j[body.slice]

    def masses(self, body: Body | None = None) -> np.ndarray:
        """(N,) particle masses, kg."""
        m = np.concatenate(self._vol) * np.array([self._materials[i].density for i in np.concatenate(self._mat)])
        return m if body is None else m[body.slice]

    def colors(self, body: Body | None = None) -> np.ndarray:
        """(N, 3) particle RGB in [0, 1]."""
        c = np.concatenate(self._color)
        return c if body is None else c[body.slice]

    def set_colors(self, colors: np.ndarray, body: Body | None = None) -> None:
        """Set particle colours (N, 3) in [0, 1] (e.g. from the real image, Real2Sim)."""
        c = np.concatenate(self._color)
        sl = slice(None) if body is None else body.slice
        c[sl] = np.asarray(colors, dtype=float)
        self._color = [c]

    def wrench(self, copy: int = 0) -> Wrench:
        """The simulated F/T sensor's samples so far (empty when no fork was added)."""
        self._copy_slice(copy)
        rows = self._samples[copy]
        d = self._drivers[copy]
        if not rows:
            z = np.zeros((0, 3))
            return Wrench(np.zeros(0), z, z, z, np.zeros(0, int), tuple(d.events) if d else ())
        t, f, m, fw, k = zip(*rows, strict=True)
        return Wrench(np.array(t), np.array(f), np.array(m), np.array(fw), np.array(k, int), tuple(d.events) if d else ())

    def freeze(self, copy: int) -> None:
        """Stop simulating copy ``copy`` (e.g. its plan is done): its particles keep their
        state and cost nothing from now on, its fork leaves the grid, its F/T stops sampling.
        The other copies run on unchanged (a frozen copy never touched them)."""
        self._copy_slice(copy)
        self._live[copy] = False
        if self._eng is not None:
            self._eng.live[copy] = 0

    def frozen(self, copy: int) -> bool:
        """Whether :meth:`freeze` was called for this copy."""
        self._copy_slice(copy)
        return not self._live[copy]

    def fork_plan_time(self, copy: int = 0) -> float:
        """Where in its plan copy ``copy``'s fork is now, s of plan time: ahead of the scene
        clock once a phase ended on its end force; +inf once its limit force froze it; nan
        without a fork."""
        self._copy_slice(copy)
        d = self._drivers[copy] if self._drivers else None
        if d is None:
            return float("nan")
        return math.inf if d.faulted else d.plan_time(self.time)

    def fork_pose(self, copy: int = 0):
        """The fork's current :class:`~mpm.sensor.ForkPose` (None without a fork)."""
        d = self._drivers[copy]
        return None if d is None else d.pose(self.time)

    def render(self, camera, copy: int = 0, radius_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth (H, W) float32 m (0: no return) from the particles."""
        from .render import render

        return render(self, camera, copy=copy, radius_m=radius_m)
