"""Bikes spawned on the ego's lane ahead of it (agents.Traffic._spawn_bike_ahead, Population.p_bike_ahead,
measured for the design preset in session 12 and left off there): off, the plain bike spawn; on, the ego
follows bikes seen end-on."""

import dataclasses

import numpy as np
import pytest

import trackstamp.sim.simulate as sim
from trackstamp.config import SimConfig
from trackstamp.sim.agents import BIKE, Traffic, _lane_edge_at, _route_point


@pytest.mark.parametrize("scenario", ["campus", "crowded", "design"])
def test_scenarios_unchanged(scenario, monkeypatch):
    """Off in every preset, and off means the plain bike spawn: never a bike ahead.
    (Until session 15 this compared a hash of the traffic states with one recorded before the bikes
    ahead existed; numpy's SIMD trigonometry differs in the last bit between CPUs, so the hash held
    only on the machine that recorded it.)"""
    assert sim.SCENARIOS[scenario].population.p_bike_ahead == 0.0

    def never(self):
        raise AssertionError("a bike ahead was spawned with p_bike_ahead 0")

    bikes = [0]
    plain = Traffic._spawn_vehicle

    def counted(self, kind, *a, **k):
        bikes[0] += kind == BIKE
        return plain(self, kind, *a, **k)

    monkeypatch.setattr(Traffic, "_spawn_bike_ahead", never)
    monkeypatch.setattr(Traffic, "_spawn_vehicle", counted)
    world, _ = sim.make_world(scenario, 60.0, 12, SimConfig())
    before = bikes[0]
    for _ in range(300):
        world.traffic.step()
    assert bikes[0] > before  # the bike spawn branch ran, always the plain one


def test_lane_edge_is_on_the_route():
    world, _ = sim.make_world("design", 60.0, 3, SimConfig())
    t, sc = world.traffic, world.traffic.scene
    route = t.routes[0]
    found = 0
    for s in np.arange(5.0, min(route.length_m, 900.0), 7.0):
        edge = _lane_edge_at(sc, route, float(s))
        if edge is None:
            continue
        found += 1
        # the edge's lane point at that fraction is the route's point: same lane, same direction
        assert np.linalg.norm(sc.lane_start_xy(*edge) - _route_point(route, float(s))) < 0.05
    assert found > 50


def _end_on_bike_steps(p: float, seed: int, n_steps: int = 900) -> tuple[int, int]:
    """(steps with a moving bike 3-30 m ahead of the ego within 2.5 m of its line and riding its way
    (|sin| of the heading difference < 0.1): seen end-on, moving bike states 3-30 m ahead), the first
    n_steps * 0.2 s of the design traffic with ``p_bike_ahead`` = p."""
    base = sim.SCENARIOS["design"]
    sim.SCENARIOS["design"] = dataclasses.replace(
        base, population=dataclasses.replace(base.population, p_bike_ahead=p))
    try:
        world, _ = sim.make_world("design", n_steps * sim.SIM_DT_S, seed, SimConfig())
    finally:
        sim.SCENARIOS["design"] = base
    t = world.traffic
    end_on = total = 0
    for _ in range(n_steps):
        t.step()
        sn = t.snapshot()
        e = int(np.flatnonzero(sn.ids == 0)[0])
        ce, se = np.cos(sn.yaw_rad[e]), np.sin(sn.yaw_rad[e])
        dx, dy = sn.x_m - sn.x_m[e], sn.y_m - sn.y_m[e]
        fx, fy = ce * dx + se * dy, -se * dx + ce * dy
        m = (sn.kind == BIKE) & (fx > 3.0) & (fx < 30.0) & (sn.v_mps > 0.5)
        dh = sn.yaw_rad[m] - sn.yaw_rad[e]
        end_on += int(np.any((np.abs(fy[m]) < 2.5) & (np.abs(np.sin(dh)) < 0.1) & (np.cos(dh) > 0)))
        total += int(m.sum())
    return end_on, total


def test_bikes_ahead_are_seen_end_on():
    with_ahead = [_end_on_bike_steps(0.25, s)[0] for s in (0, 1)]
    without = [_end_on_bike_steps(0.0, s)[0] for s in (0, 1)]
    # 3 min of design traffic, seeds 0 and 1: bikes followed end-on for minutes in all (529 + 238 steps of
    # 0.2 s at p 0.25), against moments without those spawns (0 + 12)
    assert sum(with_ahead) > 300
    assert sum(without) < 100
