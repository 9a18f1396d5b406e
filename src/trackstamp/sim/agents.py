"""Street agents: the ego car, cars/vans/trucks, bicycles/motorbikes and pedestrians.

A small microscopic traffic model stepped at a fixed ``dt``: every agent follows a route
(scene.Route); vehicles use the Intelligent Driver Model (Treiber et al. 2000) with the
nearest obstacle in their forward corridor (other vehicles, bikes, crossing pedestrians) and
red lights as leaders; pedestrians walk at their own pace, pause now and then, walk in small
groups and wait at red lights. Agents are spawned in a ring around the ego and removed when
far away, so a long log keeps a steady population near the vehicle.

Written by hand: traffic simulators (SUMO, CARLA) are far too heavy for a seeded, in-process,
pure-numpy log generator, and none gives leg-level pedestrian geometry for a 2D laser.
All arrays are vectorised over agents; the only Python loops are over spawn events.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackstamp.sim.ego import REAR_AXLE_TO_CENTRE_M
from trackstamp.sim.scene import DIRS, Route, Scene, car_colour, car_outlines

EGO, CAR, BIKE, PED = 0, 1, 2, 3
LABEL_OF_KIND = {CAR: "car", BIKE: "bike", PED: "pedestrian"}
STRIDE_M = 1.4  # one full gait cycle (two steps) of a walker
CRANK_DEV_M = 4.5  # distance ridden per crank turn
EGO_TURN_POINTS = 241  # samples of each of the ego's turns (~5 cm apart: its heading follows the curve)


@dataclass(frozen=True)
class Population:
    """Target numbers of agents of each class inside the spawn ring, and behaviour knobs."""

    n_cars: int = 18
    n_bikes: int = 4
    n_peds: int = 26
    p_group: float = 0.25
    p_ignore_light_ped: float = 0.15
    ped_pause_rate_hz: float = 1.0 / 80.0
    p_bike_ahead: float = 0.0
    """Share of the bike spawns put on the ego's own lane ahead of it (``Traffic._spawn_bike_ahead``):
    a bike the ego catches up with and follows is seen end-on for as long as their routes agree.
    0 (every preset; ``design`` measured at 0.25 and left off, sim/simulate.py): no such spawn and no
    random draw for it."""


@dataclass(frozen=True)
class Snapshot:
    """Agent states at one instant (all (n,) arrays over the agents present, ego excluded
    from ``ids`` only by ``kind``). Positions in the world frame: the body centre. The ego's
    exact pose is ``Traffic.ego_base_pose(s_m)`` (an interpolated snapshot's ego row is a
    chord, its ``s_m`` is exact)."""

    t_s: float
    ids: np.ndarray
    kind: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    v_mps: np.ndarray
    s_m: np.ndarray


class Traffic:
    """The population and its dynamics. ``step()`` advances by ``dt_s``; ``snapshot()`` gives
    the current state; ``interpolate(prev, cur, t)`` a state between two steps."""

    FIELDS_F = ("length", "width", "height", "v0", "amax", "bcomf", "T", "s0", "s", "v", "leg_r",
                "hip", "frame_w", "phase0", "pause", "lateral", "wait")
    FIELDS_I = ("kind", "sub", "leader", "ignore_light", "born_step")

    def __init__(self, scene: Scene, rng: np.random.Generator, population: Population,
                 duration_s: float, dt_s: float = 0.1, spawn_radius_m: float = 110.0) -> None:
        self.scene = scene
        self.rng = rng
        self.pop = population
        self.dt = dt_s
        self.t = 0.0
        self.k = 0
        self.spawn_r = spawn_radius_m
        self.despawn_r = spawn_radius_m + 45.0
        self.cap = 0
        self.n = 0
        self.f: dict[str, np.ndarray] = {}
        self.rgb = np.zeros((0, 4, 3))
        self.active = np.zeros(0, dtype=bool)
        self.routes: dict[int, Route] = {}
        self._grow(256)
        self._dirty = True
        self.ego_v0_next_change = 0.0
        self.ego_stop_s = np.nan
        self.ego_stop_until = -1.0
        self.ego_next_stop_t = float(rng.uniform(60.0, 180.0))
        self._spawn_ego(duration_s)
        self._fill_initial()
        self._rebuild()
        self.x, self.y, self.h = self._locate(np.flatnonzero(self.active))

    # ------------------------------------------------------------------------------ storage
    def _grow(self, cap: int) -> None:
        for name in self.FIELDS_F:
            old = self.f.get(name, np.zeros(0))
            new = np.zeros(cap)
            new[: len(old)] = old
            self.f[name] = new
        for name in self.FIELDS_I:
            old = self.f.get(name, np.zeros(0, dtype=np.int64))
            new = np.full(cap, -1 if name == "leader" else 0, dtype=np.int64)
            new[: len(old)] = old
            self.f[name] = new
        rgb = np.zeros((cap, 4, 3))
        rgb[: len(self.rgb)] = self.rgb
        self.rgb = rgb
        act = np.zeros(cap, dtype=bool)
        act[: len(self.active)] = self.active
        self.active = act
        self.cap = cap

    def _new_id(self) -> int:
        if self.n >= self.cap:
            self._grow(self.cap * 2)
        i = self.n
        self.n += 1
        self.f["born_step"][i] = self.k
        self.f["leader"][i] = -1
        return i

    # ------------------------------------------------------------------------------- spawning
    def _spawn_ego(self, duration_s: float) -> None:
        rng = self.rng
        i0, j0, d0, frac = self.scene.random_lane_start(rng)
        # start away from the border so that the first minutes look inward
        i0 = int(np.clip(i0, 1, self.scene.nx - 2))
        j0 = int(np.clip(j0, 1, self.scene.ny - 2))
        d0 = 0 if d0 in (0, 2) else 1
        # the route starts at the rear axle, REAR_AXLE_TO_CENTRE_M behind the car's centre at 0.2 of the edge
        lane = self.scene.lane_start_xy
        edge_m = float(np.linalg.norm(lane(i0, j0, d0, 1.0) - lane(i0, j0, d0, 0.0)))
        route = self.scene.vehicle_route(rng, i0, j0, d0, 0.2 - REAR_AXLE_TO_CENTRE_M / edge_m, "lane",
                                         14.0 * duration_s + 800.0, turn_points=EGO_TURN_POINTS)
        e = self._new_id()
        assert e == 0
        f = self.f
        f["kind"][e], f["sub"][e] = EGO, 0
        f["s"][e] = REAR_AXLE_TO_CENTRE_M  # the ego's s is its centre's; its rear axle starts the route
        f["length"][e], f["width"][e], f["height"][e] = 4.6, 1.8, 1.5
        f["v0"][e], f["amax"][e], f["bcomf"][e], f["T"][e], f["s0"][e] = 10.0, 1.4, 2.2, 1.5, 2.5
        self.routes[e] = route
        self.active[e] = True

    def _vehicle_params(self, i: int, kind: int) -> None:
        rng, f = self.rng, self.f
        if kind == CAR:
            sub = int(rng.choice(3, p=[0.62, 0.26, 0.12]))
            if sub == 0:
                dims = rng.uniform(3.6, 4.9), rng.uniform(1.65, 1.9), rng.uniform(1.35, 1.6)
            elif sub == 1:
                dims = rng.uniform(4.6, 6.2), rng.uniform(1.85, 2.15), rng.uniform(1.8, 2.4)
            else:
                dims = rng.uniform(7.0, 12.0), rng.uniform(2.3, 2.55), rng.uniform(2.8, 3.6)
            f["v0"][i] = rng.uniform(8.0, 14.5) if sub < 2 else rng.uniform(7.0, 11.0)
            f["amax"][i] = rng.uniform(1.2, 2.2) if sub < 2 else rng.uniform(0.7, 1.1)
            f["bcomf"][i] = rng.uniform(2.0, 3.0)
            f["T"][i] = rng.uniform(1.1, 1.8)
            f["s0"][i] = rng.uniform(1.8, 3.0)
            self.rgb[i, 0] = car_colour(rng)
            self.rgb[i, 1] = rng.uniform(20, 60, 3)  # glass
            self.rgb[i, 2] = rng.uniform(15, 35, 3)  # tyres
            self.rgb[i, 3] = [rng.uniform(170, 230)] * 3  # trim / lights
        else:
            sub = int(rng.random() < 0.25)
            if sub == 0:  # bicycle
                dims = rng.uniform(1.6, 1.9), rng.uniform(0.42, 0.6), rng.uniform(1.6, 1.85)
                f["frame_w"][i] = 0.1
                f["v0"][i] = rng.uniform(3.5, 8.0)
                f["amax"][i] = rng.uniform(0.8, 1.4)
            else:  # motorbike
                dims = rng.uniform(1.9, 2.2), rng.uniform(0.6, 0.7), rng.uniform(1.35, 1.55)
                f["frame_w"][i] = 0.55 * dims[1]
                f["v0"][i] = rng.uniform(8.0, 12.0)
                f["amax"][i] = rng.uniform(1.5, 2.5)
            f["bcomf"][i], f["T"][i], f["s0"][i] = 2.5, 1.0, 1.5
            self.rgb[i, 0] = rng.uniform(20, 235, 3)  # frame / body
            self.rgb[i, 1] = rng.uniform(20, 235, 3)  # rider top
            self.rgb[i, 2] = rng.uniform(10, 120, 3)  # rider legs
            self.rgb[i, 3] = rng.uniform(30, 240, 3)  # helmet
        f["kind"][i], f["sub"][i] = kind, sub
        f["length"][i], f["width"][i], f["height"][i] = dims
        f["phase0"][i] = rng.uniform(0, 2 * np.pi)

    def _ped_params(self, i: int) -> None:
        rng, f = self.rng, self.f
        f["kind"][i] = PED
        f["sub"][i] = int(rng.random() < 0.15)  # 1: one blob (long coat, pram, bags)
        r = rng.uniform(0.06, 0.09)
        hip = rng.uniform(0.08, 0.12)
        f["leg_r"][i], f["hip"][i] = r, hip
        if f["sub"][i] == 0:
            f["length"][i], f["width"][i] = 2 * (0.225 + r) + 0.04, 2 * (hip + r) + 0.12
        else:
            f["leg_r"][i] = rng.uniform(0.17, 0.23)
            f["length"][i], f["width"][i] = 2 * f["leg_r"][i] + 0.1, 2 * f["leg_r"][i] + 0.2
        f["height"][i] = rng.uniform(1.5, 1.95)
        f["v0"][i] = float(np.clip(rng.normal(1.3, 0.25), 0.5, 2.0))
        f["phase0"][i] = rng.uniform(0, 2 * np.pi)
        f["ignore_light"][i] = int(rng.random() < self.pop.p_ignore_light_ped)
        skin = np.array([[235, 200, 170], [200, 150, 110], [150, 100, 70], [95, 65, 45]])
        self.rgb[i, 0] = rng.uniform(15, 240, 3)  # top
        self.rgb[i, 1] = rng.choice([rng.uniform(15, 90, 3), rng.uniform(20, 240, 3)])  # trousers
        self.rgb[i, 2] = skin[rng.integers(4)] * rng.uniform(0.9, 1.05)
        self.rgb[i, 3] = rng.choice([rng.uniform(10, 60, 3), rng.uniform(60, 200, 3)])  # hair / hat

    def _spawn_vehicle(self, kind: int, r_min: float) -> bool:
        ego_xy = np.array([self.x[0], self.y[0]]) if hasattr(self, "x") else self._ego_start()
        others = self._active_xy()
        for _ in range(25):
            i0, j0, d0, frac = self.scene.random_lane_start(self.rng)
            xy = self.scene.lane_start_xy(i0, j0, d0, frac)
            dist = np.linalg.norm(xy - ego_xy)
            if not r_min <= dist <= self.spawn_r:
                continue
            if len(others) and np.min(np.linalg.norm(others - xy, axis=1)) < 12.0:
                continue
            i = self._new_id()
            self._vehicle_params(i, kind)
            lat = "curb" if (kind == BIKE and self.f["sub"][i] == 0) else "lane"
            self.routes[i] = self.scene.vehicle_route(self.rng, i0, j0, d0, frac, lat, 1000.0)
            self.f["s"][i] = 0.0
            self.f["v"][i] = self.f["v0"][i] * self.rng.uniform(0.3, 0.9)
            self.active[i] = True
            self._dirty = True
            return True
        return False

    def _spawn_bike_ahead(self) -> bool:
        """A bike on the ego's lane 40-80 m ahead of it (along the ego's route), riding the ego's way
        (a bicycle on the curb line, a motorbike in the lane, as ``_spawn_vehicle``): the ego catches up
        and follows it (IDM leader) until their routes part, seeing it end-on meanwhile
        (``Population.p_bike_ahead``); False when no straight stretch of lane with room was found (then
        nothing was drawn from the agent's own parameters)."""
        rng, sc = self.rng, self.scene
        others = self._active_xy()
        s_ego = float(self.f["s"][0])
        for _ in range(5):
            edge = _lane_edge_at(sc, self.routes[0], s_ego + float(rng.uniform(40.0, 80.0)))
            if edge is None:
                continue
            xy = sc.lane_start_xy(*edge)
            if len(others) and np.min(np.linalg.norm(others - xy, axis=1)) < 8.0:
                continue
            i = self._new_id()
            self._vehicle_params(i, BIKE)
            lat = "curb" if self.f["sub"][i] == 0 else "lane"
            self.routes[i] = sc.vehicle_route(rng, *edge, lat, 1000.0)
            self.f["s"][i] = 0.0
            self.f["v"][i] = self.f["v0"][i] * rng.uniform(0.3, 0.9)
            self.active[i] = True
            self._dirty = True
            return True
        return False

    def _spawn_pedestrians(self, r_min: float) -> bool:
        ego_xy = np.array([self.x[0], self.y[0]]) if hasattr(self, "x") else self._ego_start()
        sc, rng = self.scene, self.rng
        for _ in range(25):
            ci, cj, q = int(rng.integers(sc.nx)), int(rng.integers(sc.ny)), int(rng.integers(4))
            start = sc.corner_xy(ci, cj, q)
            if not r_min - 40 <= np.linalg.norm(start - ego_xy) <= self.spawn_r + 20:
                continue
            route_seed = int(rng.integers(2**62))
            s_start = float(rng.uniform(0.0, 80.0))
            n_members = 1 if rng.random() >= self.pop.p_group else int(rng.integers(2, 5))
            sw = min(sc.sw_x[ci], sc.sw_y[cj])
            half = max(0.0, sw / 2 - 0.45)
            centre = float(rng.uniform(-half, half))
            lats = centre + 0.55 * (np.arange(n_members) - (n_members - 1) / 2)
            lats = np.clip(lats, -sw / 2 - 0.2, sw / 2 + 0.2)
            r0 = sc.pedestrian_route(np.random.default_rng(route_seed), ci, cj, q, float(lats[0]), 450.0)
            if s_start >= r0.length_m - 5:
                continue
            p = _route_point(r0, s_start)
            if not r_min <= np.linalg.norm(p - ego_xy) <= self.spawn_r:
                continue
            leader = -1
            for m in range(n_members):
                i = self._new_id()
                self._ped_params(i)
                route = r0 if m == 0 else sc.pedestrian_route(np.random.default_rng(route_seed), ci, cj, q,
                                                               float(lats[m]), 450.0)
                self.routes[i] = route
                self.f["s"][i] = s_start + (rng.uniform(-0.6, 0.6) if m else 0.0)
                self.f["v"][i] = self.f["v0"][i]
                if m == 0:
                    leader = i
                else:
                    self.f["leader"][i] = leader
                    self.f["ignore_light"][i] = self.f["ignore_light"][leader]
                self.active[i] = True
            self._dirty = True
            return True
        return False

    def _ego_start(self) -> np.ndarray:
        return _route_point(self.routes[0], REAR_AXLE_TO_CENTRE_M)  # the car's centre

    def _active_xy(self) -> np.ndarray:
        if not hasattr(self, "x"):
            ids = np.flatnonzero(self.active[: self.n])
            return np.array([_route_point(self.routes[i], self.f["s"][i]) for i in ids]).reshape(-1, 2)
        return np.column_stack([self.x, self.y])[self.f["kind"][self._ids] != PED]

    def _fill_initial(self) -> None:
        pop = self.pop
        for _ in range(pop.n_cars):
            self._spawn_vehicle(CAR, 15.0)
        for _ in range(pop.n_bikes):
            self._spawn_vehicle(BIKE, 10.0)
        count = 0
        while count < pop.n_peds:
            before = self.n
            if not self._spawn_pedestrians(3.0):
                break
            count += self.n - before

    # ------------------------------------------------------------------------- route lookup
    def _rebuild(self) -> None:
        """Concatenate the active agents' routes for vectorised lookup."""
        ids = np.flatnonzero(self.active[: self.n])
        self._ids = ids
        pts, ss, hs, vm, offs, starts, ends = [], [], [], [], [], [], []
        st_s, st_node, st_axis, st_start, st_end = [], [], [], [], []
        off = 0.0
        n_pts = 0
        n_st = 0
        for i in ids:
            r = self.routes[i]
            pts.append(r.points_m)
            ss.append(r.s_m + off)
            hs.append(r.heading_rad)
            vm.append(r.vmax_mps)
            offs.append(off)
            starts.append(n_pts)
            n_pts += len(r.points_m)
            ends.append(n_pts)
            st_s.append(r.stop_s_m + off)
            st_node.append(r.stop_node)
            st_axis.append(r.stop_axis)
            st_start.append(n_st)
            n_st += len(r.stop_s_m)
            st_end.append(n_st)
            off += r.length_m + 10.0
        self._P = np.vstack(pts)
        self._S = np.concatenate(ss)
        self._H = np.concatenate(hs)
        self._V = np.concatenate(vm)
        self._off = np.array(offs)
        self._start = np.array(starts)
        self._end = np.array(ends)
        self._len = np.array([self.routes[i].length_m for i in ids])
        self._ST = np.concatenate(st_s + [np.array([np.inf])])
        self._STn = np.concatenate(st_node + [np.array([0])]).astype(np.int64)
        self._STa = np.concatenate(st_axis + [np.array([0])]).astype(np.int64)
        self._st_end = np.array(st_end)
        self._dirty = False

    def _lookup(self, s: np.ndarray, sel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Vertex index (into the concatenated arrays) and fraction for arc lengths ``s`` of the
        active agents (in ``self._ids`` order, or the subset ``sel`` of them)."""
        sel = slice(None) if sel is None else sel
        g = self._off[sel] + np.clip(s, 0.0, self._len[sel])
        idx = np.searchsorted(self._S, g, side="right") - 1
        idx = np.clip(idx, self._start[sel], self._end[sel] - 2)
        seg = self._S[idx + 1] - self._S[idx]
        frac = np.clip((g - self._S[idx]) / np.where(seg > 0, seg, 1.0), 0.0, 1.0)
        return idx, frac

    def _locate(self, ids: np.ndarray, s: np.ndarray | None = None):
        s = self.f["s"][self._ids] if s is None else s
        idx, frac = self._lookup(s)
        p = self._P[idx] + frac[:, None] * (self._P[idx + 1] - self._P[idx])
        h0, h1 = self._H[idx], self._H[idx + 1]
        h = _wrap(h0 + frac * _wrap(h1 - h0))
        x, y = p[:, 0], p[:, 1]
        if len(self._ids) and self._ids[0] == 0:  # the ego: a car, its rear axle on the path
            x[0], y[0], h[0] = self._ego_centre(float(s[0]))
        return x, y, h

    def ego_base_pose(self, s_m: float) -> tuple[float, float, float]:
        """World pose (x, y, yaw) of the ego's base_link (rear axle) when its centre is at arc
        length ``s_m``: the rear axle is on the route ``REAR_AXLE_TO_CENTRE_M`` behind, heading
        along the path (``car_pose_on_route``), so it moves along its heading as a car's rear
        axle does (no sideways slip) and dead reckoning from speed and yaw rate is exact."""
        return car_pose_on_route(self.routes[0], s_m - REAR_AXLE_TO_CENTRE_M)

    def _ego_centre(self, s_m: float) -> tuple[float, float, float]:
        """The ego's body centre: ``REAR_AXLE_TO_CENTRE_M`` ahead of its rear axle (in turns a
        little outside the path, as a car's body)."""
        x, y, h = self.ego_base_pose(s_m)
        return x + REAR_AXLE_TO_CENTRE_M * np.cos(h), y + REAR_AXLE_TO_CENTRE_M * np.sin(h), h

    # ------------------------------------------------------------------------------ dynamics
    def step(self) -> None:
        """Advance every agent by ``dt_s`` (IDM for vehicles, walking model for pedestrians)."""
        if self._dirty:
            self._rebuild()
            self.x, self.y, self.h = self._locate(self._ids)
        f, ids, dt = self.f, self._ids, self.dt
        kind = f["kind"][ids]
        s = f["s"][ids]
        v = f["v"][ids]
        L, W = f["length"][ids], f["width"][ids]
        x, y, h = self.x, self.y, self.h
        veh = np.flatnonzero(kind != PED)
        ped = np.flatnonzero(kind == PED)
        acc = np.zeros(len(ids))

        # next stop point (traffic light) per agent
        front = s + np.where(kind == PED, 0.1, L / 2)
        sidx = np.searchsorted(self._ST, self._off + front - 0.8, side="left")
        has_stop = sidx < self._st_end
        sidx_c = np.where(has_stop, sidx, len(self._ST) - 1)
        stop_gap = np.where(has_stop, self._ST[sidx_c] - self._off - front, np.inf)
        green = self.scene.light_green(self.t, self._STa[sidx_c], self._STn[sidx_c])
        red = has_stop & ~green

        if len(veh):
            # leaders in the forward corridor
            cv, sv = np.cos(h[veh]), np.sin(h[veh])
            rx = x[None, :] - x[veh, None]
            ry = y[None, :] - y[veh, None]
            dx = rx * cv[:, None] + ry * sv[:, None]
            dy = -rx * sv[:, None] + ry * cv[:, None]
            dh = h[None, :] - h[veh, None]
            cdh, sdh = np.abs(np.cos(dh)), np.abs(np.sin(dh))
            ext_long = cdh * L[None, :] / 2 + sdh * W[None, :] / 2
            ext_lat = sdh * L[None, :] / 2 + cdh * W[None, :] / 2
            corr = (dx > 0) & (dx < 60.0) & (np.abs(dy) < W[veh, None] / 2 + ext_lat + 0.35)
            corr[np.arange(len(veh)), veh] = False
            # deadlock breaker: after waiting long for a crossing vehicle, edge through
            impatient = f["wait"][ids[veh]] > 6.0
            if impatient.any():
                crossing = (np.cos(dh) < 0.8) & (kind[None, :] != PED)
                corr &= ~(impatient[:, None] & crossing)
            # mutual conflicts between vehicles (crossing paths): the lower id goes first
            cvv = corr[:, veh]
            mutual = cvv & cvv.T & (np.cos(dh[:, veh]) < 0.95)
            low = ids[veh][:, None] < ids[veh][None, :]
            cvv = cvv & ~(mutual & low)
            corr[:, veh] = cvv
            gap = np.where(corr, dx - L[veh, None] / 2 - ext_long, np.inf)
            j = np.argmin(gap, axis=1)
            g_lead = gap[np.arange(len(veh)), j]
            v_lead = v[j] * np.cos(dh[np.arange(len(veh)), j])
            # red light as a standing leader, unless too close to stop comfortably
            sg = stop_gap[veh]
            vv = v[veh]
            stop_ok = red[veh] & (sg > -0.5) & ((vv * vv) / (2 * np.maximum(sg, 0.1)) < 3.5)
            use_stop = stop_ok & (sg < g_lead)
            g_lead = np.where(use_stop, sg, g_lead)
            v_lead = np.where(use_stop, 0.0, v_lead)
            # ego behaviours: stops by the road, changes of pace
            is_ego = ids[veh] == 0
            if is_ego.any():
                self._ego_behaviour()
                if np.isfinite(self.ego_stop_s):
                    e = np.flatnonzero(is_ego)[0]
                    ge = self.ego_stop_s - front[veh][e]
                    if ge < g_lead[e]:
                        g_lead[e], v_lead[e] = ge, 0.0
            # IDM
            idx_a, _ = self._lookup(s[veh] + np.maximum(6.0, vv * vv / 3.0), veh)
            idx_c, _ = self._lookup(s[veh], veh)
            vmax = np.minimum(self._V[idx_a], self._V[idx_c])
            v0 = np.minimum(f["v0"][ids[veh]], vmax)
            a, b = f["amax"][ids[veh]], f["bcomf"][ids[veh]]
            s_star = f["s0"][ids[veh]] + vv * f["T"][ids[veh]] + vv * (vv - v_lead) / (2 * np.sqrt(a * b))
            free = np.maximum(a * (1 - (vv / np.maximum(v0, 0.1)) ** 4), -3.0)
            inter = np.where(np.isfinite(g_lead), -a * (np.maximum(s_star, 0.0) / np.maximum(g_lead, 0.1)) ** 2, 0.0)
            acc[veh] = np.clip(free + inter, -8.0, a)
            blocked = (vv < 0.2) & np.isfinite(g_lead) & ~use_stop
            wv = f["wait"][ids[veh]]
            # impatience lasts until the vehicle is really under way again
            f["wait"][ids[veh]] = np.where(blocked, wv + dt, np.where((wv > 6.0) & (vv < 3.0), wv, 0.0))

        if len(ped):
            pid = ids[ped]
            pause = f["pause"][pid]
            sp = s[ped]
            # pauses (chatting, phone) but not on a crossing
            prev_stop = self._ST[np.maximum(sidx[ped] - 1, 0)] - self._off[ped]
            on_crossing = (sidx[ped] > 0) & (sp - prev_stop < 14.0) & (sp - prev_stop > -0.5)
            start = (pause <= 0) & ~on_crossing & (self.rng.random(len(ped)) < self.pop.ped_pause_rate_hz * dt)
            pause = np.where(start, self.rng.uniform(2.0, 14.0, len(ped)), pause - dt)
            f["pause"][pid] = pause
            wait = red[ped] & (stop_gap[ped] < 0.3) & (stop_gap[ped] > -0.6) & (f["ignore_light"][pid] == 0)
            target = np.where((pause > 0) | wait, 0.0, f["v0"][pid])
            vp = v[ped] + (target - v[ped]) * min(1.0, dt / 0.4)
            # group members keep with their leader
            lead = f["leader"][pid]
            has_lead = (lead >= 0)
            if has_lead.any():
                lead_pos = np.searchsorted(ids, np.where(has_lead, lead, 0))
                lead_ok = has_lead & (lead_pos < len(ids))
                lead_ok &= ids[np.minimum(lead_pos, len(ids) - 1)] == lead
                lp = np.minimum(lead_pos, len(ids) - 1)
                # close a gap to the leader along the route by walking a little faster or slower
                ds = s[lp] - sp
                vp = np.where(lead_ok, np.clip(v[lp] + 0.3 * np.clip(ds, -1.0, 1.0), 0.0, 2.2), vp)
            acc[ped] = (vp - v[ped]) / dt

        v_new = np.maximum(0.0, v + acc * dt)
        s_new = s + 0.5 * (v + v_new) * dt
        f["v"][ids] = v_new
        f["s"][ids] = s_new
        self.t += dt
        self.k += 1
        self.x, self.y, self.h = self._locate(ids, s_new)
        self._despawn_and_spawn()

    def _ego_behaviour(self) -> None:
        f, rng = self.f, self.rng
        if self.t >= self.ego_v0_next_change:
            f["v0"][0] = rng.choice([rng.uniform(6.0, 8.5), rng.uniform(8.5, 11.1)], p=[0.3, 0.7])
            self.ego_v0_next_change = self.t + rng.uniform(15.0, 50.0)
        if np.isnan(self.ego_stop_s) and self.t >= self.ego_next_stop_t:
            v = f["v"][0]
            self.ego_stop_s = f["s"][0] + f["length"][0] / 2 + v * v / (2 * 1.5) + 4.0
            self.ego_stop_until = -1.0
        if np.isfinite(self.ego_stop_s):
            if f["v"][0] < 0.05 and self.ego_stop_until < 0:
                self.ego_stop_until = self.t + rng.uniform(3.0, 12.0)
            if 0 <= self.ego_stop_until <= self.t:
                self.ego_stop_s = np.nan
                self.ego_next_stop_t = self.t + rng.uniform(80.0, 200.0)

    def _despawn_and_spawn(self) -> None:
        f, ids = self.f, self._ids
        ex, ey = self.x[0], self.y[0]
        dist = np.hypot(self.x - ex, self.y - ey)
        gone = ((f["s"][ids] >= self._len - 0.3) | (dist > self.despawn_r)) & (ids != 0)
        if gone.any():
            self.active[ids[gone]] = False
            for i in ids[gone]:
                self.routes.pop(int(i), None)
            self._dirty = True
        kind = f["kind"][ids]
        near = (dist <= self.spawn_r) & ~gone
        n_car = int(np.sum(near & (kind == CAR)))
        n_bike = int(np.sum(near & (kind == BIKE)))
        n_ped = int(np.sum(near & (kind == PED)))
        r_min = 0.55 * self.spawn_r
        every = max(1, int(round(0.3 / self.dt)))  # a spawn attempt about every 0.3 s
        if self.k % every == 0:
            if n_car < self.pop.n_cars:
                self._spawn_vehicle(CAR, r_min)
            if n_bike < self.pop.n_bikes and self.rng.random() < 0.3 * every * self.dt / 0.3:
                if self.pop.p_bike_ahead > 0 and self.rng.random() < self.pop.p_bike_ahead:
                    self._spawn_bike_ahead()
                else:
                    self._spawn_vehicle(BIKE, r_min)
            if n_ped < self.pop.n_peds:
                self._spawn_pedestrians(r_min)
        if self._dirty:
            self._rebuild()
            self.x, self.y, self.h = self._locate(self._ids)

    # ------------------------------------------------------------------------------ outputs
    def snapshot(self) -> Snapshot:
        ids = self._ids
        return Snapshot(self.t, ids.copy(), self.f["kind"][ids].copy(), self.x.copy(), self.y.copy(),
                        self.h.copy(), self.f["v"][ids].copy(), self.f["s"][ids].copy())


def interpolate(a: Snapshot, b: Snapshot, t_s: float) -> Snapshot:
    """The state at ``t_s`` in [a.t_s, b.t_s] of the agents present in both snapshots."""
    common, ia, ib = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    w = 0.0 if b.t_s <= a.t_s else (t_s - a.t_s) / (b.t_s - a.t_s)
    return Snapshot(
        t_s, common, a.kind[ia],
        a.x_m[ia] + w * (b.x_m[ib] - a.x_m[ia]),
        a.y_m[ia] + w * (b.y_m[ib] - a.y_m[ia]),
        _wrap(a.yaw_rad[ia] + w * _wrap(b.yaw_rad[ib] - a.yaw_rad[ia])),
        a.v_mps[ia] + w * (b.v_mps[ib] - a.v_mps[ia]),
        a.s_m[ia] + w * (b.s_m[ib] - a.s_m[ia]),
    )


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def car_pose_on_route(r: Route, s: float) -> tuple[float, float, float]:
    """Pose (x, y, yaw) of a car's rear axle at arc length ``s`` (clipped) of route ``r`` with
    its heading the direction of motion: each segment's direction, blended linearly across a
    vertex over half the shorter neighbouring segment on either side. Blending, not the vertex
    average of ``Route.heading_rad`` spread over a whole (maybe 100 m) segment, keeps the
    sideways slip at most sin(turn at a vertex / 2) of the speed, and its integral returns to
    zero past every vertex, so dead reckoning along the path is exact to second order."""
    pts, sv = r.points_m, r.s_m
    s = float(np.clip(s, 0.0, r.length_m))
    k = int(np.clip(np.searchsorted(sv, s, side="right") - 1, 0, len(sv) - 2))
    seg = sv[k + 1] - sv[k]
    u = s - sv[k]
    w = float(np.clip(u / seg, 0.0, 1.0)) if seg > 0 else 0.0
    p = pts[k] + w * (pts[k + 1] - pts[k])

    def direction(j: int) -> float:
        d = pts[j + 1] - pts[j]
        return float(np.arctan2(d[1], d[0]))

    h = direction(k)
    if k > 0:
        half = 0.5 * min(seg, sv[k] - sv[k - 1])
        if u < half:
            h -= _wrap(h - direction(k - 1)) * (half - u) / (2.0 * half)
    if k < len(sv) - 2:
        half = 0.5 * min(seg, sv[k + 2] - sv[k + 1])
        if seg - u < half:
            h += _wrap(direction(k + 1) - h) * (half - (seg - u)) / (2.0 * half)
    return float(p[0]), float(p[1]), float(_wrap(h))


def _lane_edge_at(scene: Scene, r: Route, s: float) -> tuple[int, int, int, float] | None:
    """The directed street edge (i, j, d) and fraction along it (``Scene.lane_start_xy``'s arguments)
    of the point at arc length ``s`` of the vehicle route ``r``; None inside a turn or an intersection
    (the route's direction there is not a street's) or near an edge's ends."""
    p, q = _route_point(r, s), _route_point(r, s + 1.0)
    h = float(np.arctan2(q[1] - p[1], q[0] - p[0]))
    d = int(np.round(h / (np.pi / 2))) % 4
    if abs(_wrap(h - d * np.pi / 2)) > 0.05:
        return None
    axis = d % 2
    coords = scene.xs_m if axis == 0 else scene.ys_m
    k = int(np.searchsorted(coords, p[axis])) - (1 if DIRS[d][axis] > 0 else 0)
    m = int(np.argmin(np.abs((scene.ys_m if axis == 0 else scene.xs_m) - p[1 - axis])))
    i, j = (k, m) if axis == 0 else (m, k)
    if not (scene.has_node(i, j) and scene.has_node(i + int(DIRS[d][0]), j + int(DIRS[d][1]))):
        return None
    a, b = scene.lane_start_xy(i, j, d, 0.0), scene.lane_start_xy(i, j, d, 1.0)
    frac = float(np.dot(p - a, DIRS[d]) / max(np.linalg.norm(b - a), 1e-9))
    return (i, j, d, frac) if 0.02 <= frac <= 0.9 else None


def _route_point(r: Route, s: float) -> np.ndarray:
    s = float(np.clip(s, 0.0, r.length_m))
    return np.column_stack([np.interp(s, r.s_m, r.points_m[:, 0]), np.interp(s, r.s_m, r.points_m[:, 1])])[0]


# ---------------------------------------------------------------------------- laser geometry
@dataclass(frozen=True)
class AgentShapes:
    """Laser primitives of the agents at one instant (world frame): segments with their owner's
    agent id, circles with their owner's id."""

    seg_p0_m: np.ndarray
    seg_p1_m: np.ndarray
    seg_owner: np.ndarray
    circ_c_m: np.ndarray
    circ_r_m: np.ndarray
    circ_owner: np.ndarray
    seg_row: np.ndarray
    circ_row: np.ndarray


def agent_shapes(snap: Snapshot, traffic_fields: dict[str, np.ndarray], keep: np.ndarray) -> AgentShapes:
    """Cross-sections at scan height of the agents ``keep`` (bool over ``snap.ids``):
    cars as chamfered rectangles; bikes as a thin frame box plus the rider's two legs
    (pedalling); pedestrians as two legs with a gait (or one blob)."""
    f = traffic_fields
    rows = np.flatnonzero(keep)
    ids = snap.ids[keep]
    kind = snap.kind[keep]
    x, y, h, s, v = snap.x_m[keep], snap.y_m[keep], snap.yaw_rad[keep], snap.s_m[keep], snap.v_mps[keep]
    L, W = f["length"][ids], f["width"][ids]
    c, sn = np.cos(h), np.sin(h)
    seg0, seg1, sego, cc, cr, co, segr, circr = [], [], [], [], [], [], [], []

    m = kind == CAR
    if m.any():
        o = car_outlines(x[m], y[m], h[m], L[m], W[m])
        seg0.append(o.reshape(-1, 2))
        seg1.append(np.roll(o, -1, axis=1).reshape(-1, 2))
        sego.append(np.repeat(ids[m], 8))
        segr.append(np.repeat(rows[m], 8))

    m = kind == BIKE
    if m.any():
        fl = np.where(f["sub"][ids[m]] == 0, 0.85, 0.9) * L[m]
        fw = f["frame_w"][ids[m]]
        lx = np.stack([fl / 2, -fl / 2, -fl / 2, fl / 2], axis=1)
        ly = np.stack([fw / 2, fw / 2, -fw / 2, -fw / 2], axis=1)
        cm, sm = c[m][:, None], sn[m][:, None]
        px = x[m][:, None] + cm * lx - sm * ly
        py = y[m][:, None] + sm * lx + cm * ly
        o = np.stack([px, py], axis=2)
        seg0.append(o.reshape(-1, 2))
        seg1.append(np.roll(o, -1, axis=1).reshape(-1, 2))
        sego.append(np.repeat(ids[m], 4))
        segr.append(np.repeat(rows[m], 4))
        ph = f["phase0"][ids[m]] + 2 * np.pi * s[m] / CRANK_DEV_M
        amp = np.where(f["sub"][ids[m]] == 0, 0.15, 0.0)
        lxs = np.stack([0.05 + amp * np.sin(ph), 0.05 - amp * np.sin(ph)], axis=1) - np.where(
            f["sub"][ids[m]] == 0, 0.0, 0.1)[:, None]
        lys = np.stack([fw / 2 + 0.075, -fw / 2 - 0.075], axis=1)
        cc.append(np.stack([x[m][:, None] + cm * lxs - sm * lys, y[m][:, None] + sm * lxs + cm * lys], axis=2).reshape(-1, 2))
        cr.append(np.full(2 * int(m.sum()), 0.065))
        co.append(np.repeat(ids[m], 2))
        circr.append(np.repeat(rows[m], 2))

    m = (kind == PED) & (f["sub"][ids] == 0)
    if m.any():
        ph = f["phase0"][ids[m]] + 2 * np.pi * s[m] / STRIDE_M
        amp = 0.18 * np.clip(v[m] / 1.3, 0.0, 1.25)
        hip = f["hip"][ids[m]]
        lxs = np.stack([amp * np.sin(ph), -amp * np.sin(ph)], axis=1)
        lys = np.stack([hip, -hip], axis=1)
        cm, sm = c[m][:, None], sn[m][:, None]
        cc.append(np.stack([x[m][:, None] + cm * lxs - sm * lys, y[m][:, None] + sm * lxs + cm * lys], axis=2).reshape(-1, 2))
        cr.append(np.repeat(f["leg_r"][ids[m]], 2))
        co.append(np.repeat(ids[m], 2))
        circr.append(np.repeat(rows[m], 2))
    m = (kind == PED) & (f["sub"][ids] == 1)
    if m.any():
        cc.append(np.column_stack([x[m], y[m]]))
        cr.append(f["leg_r"][ids[m]])
        co.append(ids[m])
        circr.append(rows[m])

    def cat(parts, shape):
        return np.concatenate(parts) if parts else np.zeros(shape)

    return AgentShapes(cat(seg0, (0, 2)), cat(seg1, (0, 2)), cat(sego, (0,)).astype(np.int64),
                       cat(cc, (0, 2)), cat(cr, (0,)), cat(co, (0,)).astype(np.int64),
                       cat(segr, (0,)).astype(np.int64), cat(circr, (0,)).astype(np.int64))
