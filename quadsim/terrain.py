"""Terrains as data (``terrains/*.toml``): slopes, stairs and rough ground in the scene.

Each terrain is built into the scene with MjSpec, as static geoms of the world body named
``terrain_*`` (collision group 0, the ground's), of a material of the material table (steel
unless the file says otherwise). The controller knows the terrain (perception is out of scope):
:meth:`Terrain.height` and :meth:`Terrain.normal` are the exact ground under any point, for the
footholds, the trunk's height and attitude references and the friction cones.

Kinds (x forward from the start, the robot starting at x = 0 facing +x):

* ``flat``: the steel plane;
* ``slope``: ``run_in`` m of flat ground, then a slope of ``angle`` (rad; negative: down) for
  ``length`` m, then flat again at the slope's end height; a down slope starts on a platform;
* ``stairs``: ``run_in`` m of flat, ``steps`` steps of ``rise`` x ``run`` m, then a ``landing``;
* ``heightfield``: ``run_in`` m of flat, then a seeded random field of ``amplitude`` (peak
  deviation from its mean) over ``length`` x ``width`` m in cells of ``cell`` m, smoothed over
  ``smoothing`` cells so a foot is not trapped between cells. The field lies on the floor
  (heights 0 to about 2 ``amplitude``) and fades in over its first and last 0.5 m.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from quadsim.config import from_mapping, read_toml, shipped_file, spec
from quadsim.contact import load_materials
from quadsim.errors import ConfigError

TERRAINS_DIR = Path(__file__).resolve().parent.parent / "terrains"
KINDS = ("flat", "slope", "stairs", "heightfield")
"""Terrain kinds."""
_THICK = 0.5
"""Thickness of the terrain's boxes below their top [m]."""
_FLAT = 50.0
"""Length of the flat top after an up slope, and of the platform behind a down slope [m]."""
EDGE_MARGIN = 0.03
"""Least distance from a foot's rim to a stair's edge at a foothold [m]."""
_FADE = 0.5
"""Distance over which a height field fades in from the floor at its edges [m]."""


@dataclass(frozen=True)
class TerrainSpec:
    """A terrain file."""

    name: str = "flat"
    """Name, for summary.json and the logs (a file without one: its file name)."""
    kind: str = field(default="flat", metadata=spec(choices=KINDS))
    """What the ground is (module docstring)."""
    material: str = ""
    """Material of the terrain (models/materials.toml); empty: the scene's ground material."""
    run_in: float = field(default=2.0, metadata=spec(0.5, 100.0))
    """Flat ground before the feature [m]: the robot starts at x = 0 on flat ground, its front
    feet 0.25 m ahead of the trunk, so at least 0.5 m."""
    angle: float = field(default=0.0, metadata=spec(-0.6, 0.6))
    """Slope angle [rad] (10 deg = 0.174533); negative goes down."""
    length: float = field(default=6.0, metadata=spec(0.0, 100.0, lo_open=True))
    """Length of the slope along x, or of the height field [m]."""
    width: float = field(default=4.0, metadata=spec(0.0, 100.0, lo_open=True))
    """Width of the terrain's features across y [m]."""
    steps: int = field(default=5, metadata=spec(1, 100))
    """Number of stair steps."""
    rise: float = field(default=0.06, metadata=spec(0.0, 0.5, lo_open=True))
    """Height of one step [m]."""
    run: float = field(default=0.30, metadata=spec(0.05, 2.0))
    """Depth of one step [m]."""
    landing: float = field(default=50.0, metadata=spec(0.0, 100.0))
    """Flat top after the stairs [m]; beyond it the ground drops back to the floor."""
    amplitude: float = field(default=0.02, metadata=spec(0.0, 0.2))
    """Peak deviation of the height field from its mean [m]."""
    cell: float = field(default=0.05, metadata=spec(0.01, 1.0))
    """Height field cell size [m]."""
    smoothing: int = field(default=2, metadata=spec(0, 20))
    """Box-filter passes over the random heights (cells) [-]."""
    seed: int = field(default=0, metadata=spec(0, 2**32 - 1))
    """Seed of the height field's random numbers (the terrain is reproducible)."""


def load_terrain(path: str | Path) -> TerrainSpec:
    """Load a terrain file; a bare name means ``terrains/<name>.toml``.

    Raises:
      ConfigError: Unknown key, wrong type or value out of range, naming the field.
    """
    path = shipped_file(path, TERRAINS_DIR, "terrain")
    table = read_toml(path)  # its errors name the file already
    try:
        spec_ = from_mapping(TerrainSpec, {"name": path.stem, **table})
        if spec_.material:
            try:
                load_materials().material(spec_.material)
            except ConfigError as exc:
                raise ConfigError(f"material: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return spec_


def spec_from_metadata(meta: Mapping[str, str]) -> TerrainSpec | None:
    """The terrain a run's MCAP metadata names (``terrain.<field>`` strings), None if flat.

    Raises:
      ConfigError: A field that does not read as its type, naming it.
    """
    if meta.get("terrain", "flat") == "flat" or "terrain.kind" not in meta:
        return None
    table: dict[str, object] = {}
    for f in dataclasses.fields(TerrainSpec):
        key = f"terrain.{f.name}"
        if key not in meta:
            continue
        text = meta[key]
        try:
            table[f.name] = {"float": float, "int": int}.get(str(f.type), str)(text)
        except ValueError:
            raise ConfigError(f"MCAP metadata {key} = {text!r} is not a {f.type}") from None
    return from_mapping(TerrainSpec, table, prefix="terrain")


class Terrain:
    """The ground of a terrain: its height and normal anywhere, and its geoms."""

    def __init__(self, spec_: TerrainSpec) -> None:
        self.spec = spec_
        self._field: np.ndarray | None = None
        if spec_.kind == "heightfield":
            rng = np.random.default_rng(spec_.seed)
            nx = max(2, int(round(spec_.length / spec_.cell)) + 1)
            ny = max(2, int(round(spec_.width / spec_.cell)) + 1)
            h = rng.uniform(-1.0, 1.0, (ny, nx))
            for _ in range(spec_.smoothing):
                padded = np.pad(h, 1, mode="edge")
                h = (
                    sum(
                        padded[1 + dy : 1 + dy + ny, 1 + dx : 1 + dx + nx]
                        for dy in (-1, 0, 1)
                        for dx in (-1, 0, 1)
                    )
                    / 9.0
                )
            h -= h.mean()
            peak = float(np.abs(h).max())
            h *= spec_.amplitude / peak if peak > 0 else 0.0
            # The field lies on the floor plane, which would hide its hollows: lift it to
            # min 0 and fade it in over _FADE m at its edges, so it meets the floor without
            # a step the robot would trip on.
            h -= h.min()
            xs = np.arange(nx) * spec_.cell
            ys = np.arange(ny) * spec_.cell
            fx = np.clip(np.minimum(xs, xs[-1] - xs) / _FADE, 0.0, 1.0)
            fy = np.clip(np.minimum(ys, ys[-1] - ys) / _FADE, 0.0, 1.0)
            self._field = h * np.outer(fy, fx)

    # -- the ground ---------------------------------------------------------------------

    @property
    def base(self) -> float:
        """Height of the ground where the robot starts [m] (a down slope's platform)."""
        s = self.spec
        return s.length * math.tan(-s.angle) if s.kind == "slope" and s.angle < 0 else 0.0

    def kernel_params(self) -> tuple[np.ndarray, np.ndarray]:
        """(parameters, height field) for the compiled ground (quadsim.control.kernels).

        The parameters: (kind, run_in, length, tan(angle), base, flat extent, steps, rise,
        run, the stairs' far end, cell, half width, edge margin), each as :meth:`height`,
        :meth:`safe_x` and :meth:`normals` compute them.
        """
        s = self.spec
        kind = float(KINDS.index(s.kind))
        end = s.run_in + s.steps * s.run + s.landing
        params = np.array([
            kind, s.run_in, s.length, math.tan(s.angle), self.base, _FLAT, s.steps, s.rise,
            s.run, end, s.cell, s.width / 2, EDGE_MARGIN,
        ], dtype=float)  # fmt: skip
        field = self._field if self._field is not None else np.zeros((2, 2))
        return params, np.ascontiguousarray(field, dtype=float)

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground height under (x, y) [m], vectorised."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        s = self.spec
        if s.kind == "flat":
            return np.zeros(np.broadcast(x, y).shape)
        if s.kind == "slope":
            along = np.clip(x - s.run_in, 0.0, s.length)
            z = self.base + along * math.tan(s.angle) + 0.0 * y
            # Beyond the flat top (up) or behind the platform (down) the ground drops back to
            # the floor, as the boxes do.
            return np.where((x <= s.run_in + s.length + _FLAT) & (x >= -_FLAT), z, 0.0)
        if s.kind == "stairs":
            k = np.floor((x - s.run_in) / s.run) + 1
            top = np.clip(k, 0, s.steps) * s.rise
            end = s.run_in + s.steps * s.run + s.landing  # the landing's far edge drops
            return np.where(x <= end, top, 0.0) + 0.0 * y
        return self._field_height(x, y)

    def _field_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The height field as MuJoCo triangulates it (two triangles a cell)."""
        s, h = self.spec, self._field
        ny, nx = h.shape
        u = (x - s.run_in) / s.cell
        v = (y + s.width / 2) / s.cell
        # A diverged state's NaN must not become an index.
        u = np.where(np.isfinite(u), u, -1.0)
        v = np.where(np.isfinite(v), v, -1.0)
        inside = (u >= 0) & (u <= nx - 1) & (v >= 0) & (v <= ny - 1)
        u = np.clip(u, 0, nx - 1 - 1e-9)
        v = np.clip(v, 0, ny - 1 - 1e-9)
        i, j = np.floor(v).astype(int), np.floor(u).astype(int)
        fu, fv = u - j, v - i
        h00, h01 = h[i, j], h[i, j + 1]
        h10, h11 = h[i + 1, j], h[i + 1, j + 1]
        # MuJoCo splits each cell along the diagonal (0,0)-(1,1).
        lower = fu >= fv
        z = np.where(
            lower,
            h00 + fu * (h01 - h00) + fv * (h11 - h01),
            h00 + fv * (h10 - h00) + fu * (h11 - h10),
        )
        return np.where(inside, z, 0.0)

    def safe_x(
        self, x: np.ndarray, foot_radius: float, side: np.ndarray | None = None
    ) -> np.ndarray:
        """Foothold x moved off the stairs' edges [m], vectorised.

        A foot centre within ``foot_radius + EDGE_MARGIN`` of a riser would land on a nose or
        against a face: it moves to that distance before the edge or after it, the nearer
        side, or the side ``side`` holds (-1 before, +1 after, 0 not chosen yet; updated in
        place, so a foothold drifting over an edge during a swing keeps its side instead of
        jumping across). On other kinds x is returned as it is.
        """
        x = np.array(x, dtype=float)
        s = self.spec
        if s.kind != "stairs":
            return x
        margin = foot_radius + EDGE_MARGIN
        k = np.clip(np.round((x - s.run_in) / s.run), 0, s.steps - 1)
        edge = s.run_in + k * s.run
        near = np.abs(x - edge) < margin
        nearest = np.where(x >= edge, 1.0, -1.0)
        if side is None:
            chosen = nearest
        else:
            side[:] = np.where(near & (side == 0), nearest, side)
            chosen = np.where(side == 0, nearest, side)
        return np.where(near, edge + chosen * margin, x)

    def normals(self, x: np.ndarray, y: np.ndarray, d: float = 0.01) -> np.ndarray:
        """Unit ground normals at points (x, y), from the heights ``d`` either side, (n, 3).

        Stairs are level everywhere a foot may stand (:meth:`safe_x`): their normal is +z.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        y = np.atleast_1d(np.asarray(y, dtype=float))
        n = np.zeros((x.size, 3))
        n[:, 2] = 1.0
        if self.spec.kind in ("flat", "stairs"):
            return n
        # One height call for the four neighbours of every point.
        h = self.height(
            np.concatenate([x + d, x - d, x, x]), np.concatenate([y, y, y + d, y - d])
        ).reshape(4, -1)
        n[:, 0] = -(h[0] - h[1]) / (2 * d)
        n[:, 1] = -(h[2] - h[3]) / (2 * d)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def normal(self, x: float, y: float, d: float = 0.01) -> np.ndarray:
        """Unit ground normal at (x, y), shape (3,) (see :meth:`normals`)."""
        return self.normals(x, y, d)[0]

    # -- the scene -------------------------------------------------------------------------

    def add_to(self, spec: mujoco.MjSpec, friction, solref, solimp) -> None:
        """Add the terrain's geoms to a scene spec (priority 1, as the floor)."""
        s = self.spec
        half_w = s.width / 2

        def box(name: str, center, half, angle: float = 0.0) -> None:
            q = [math.cos(angle / 2), 0.0, -math.sin(angle / 2), 0.0]  # about -y: up along +x
            g = spec.worldbody.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=list(center),
                size=list(half),
                quat=q,
                rgba=[0.55, 0.57, 0.6, 1.0],
            )
            _contact(g, friction, solref, solimp)

        if s.kind == "slope":
            a, top = s.angle, s.length * math.tan(abs(s.angle))
            length = s.length / math.cos(a)
            cx = s.run_in + s.length / 2
            cz = self.base + s.length * math.tan(a) / 2
            # The slab's top face passes through the slope's line.
            nz = math.cos(a)
            box("terrain_slope", (cx + _THICK * math.sin(a), 0.0, cz - _THICK * nz),
                (length / 2, half_w, _THICK), a)  # fmt: skip
            end_z = self.base + s.length * math.tan(a)
            if a > 0:
                box("terrain_top", (s.run_in + s.length + _FLAT / 2, 0.0, end_z - _THICK),
                    (_FLAT / 2, half_w, _THICK))  # fmt: skip
            else:
                box("terrain_platform", ((s.run_in - _FLAT) / 2, 0.0, top - _THICK),
                    ((s.run_in + _FLAT) / 2, half_w, _THICK))  # fmt: skip
        elif s.kind == "stairs":
            for k in range(s.steps):
                x0 = s.run_in + k * s.run
                last = k == s.steps - 1
                depth = s.run + (s.landing if last else 0.0)
                z = (k + 1) * s.rise
                box(f"terrain_step{k}", (x0 + depth / 2, 0.0, z / 2), (depth / 2, half_w, z / 2))
        elif s.kind == "heightfield":
            h = self._field
            ny, nx = h.shape
            lo, hi = float(h.min()), float(h.max())
            span = max(hi - lo, 1e-6)
            name = "terrain_field"
            spec.add_hfield(
                name=name,
                size=[(nx - 1) * s.cell / 2, (ny - 1) * s.cell / 2, span, 0.05],
                nrow=ny,
                ncol=nx,
                userdata=((h - lo) / span).ravel().tolist(),
            )
            g = spec.worldbody.add_geom(
                name="terrain_field",
                type=mujoco.mjtGeom.mjGEOM_HFIELD,
                hfieldname=name,
                pos=[s.run_in + (nx - 1) * s.cell / 2, 0.0, lo],
                rgba=[0.55, 0.57, 0.6, 1.0],
            )
            _contact(g, friction, solref, solimp)


def _contact(g, friction, solref, solimp) -> None:
    g.priority = 1
    g.condim = 3
    g.friction = list(friction)
    g.solref = list(solref)
    g.solimp = list(solimp)
