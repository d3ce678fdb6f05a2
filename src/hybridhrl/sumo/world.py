"""One libsumo simulation of our intersection, reloaded for each episode.

    with SumoWorld(params, model="krauss") as world:
        world.reset(scene, seed)              # our initial scene into SUMO (time 0)
        world.step(ego)                        # place the ego, advance 0.1 s
        cars = world.cars()                    # SUMO's traffic as arrays (CarArrays)

SUMO drives the background traffic with its own car-following model (Krauss by default, IDM
selectable) and junction model, around an ego that we step ourselves: `step` places it with
`moveToXY` (its front bumper, SUMO's reference point) and sets its speed, with SUMO's speed
and lane-change checks off for it, so SUMO's cars see it and react to it.

The episode starts from our scene (`hybridhrl.scenarios`): every car of it at its place, speed
and desired speed (SUMO's speedFactor), the go-straight blocker held still. New cars enter at
the arm ends as ours do (`hybridhrl.sim.traffic.reenter`): one per lane when the last car of
the lane is its entry gap (minimum plus an exponential, `TrafficParams`) ahead, at the highest
speed SUMO deems safe, with a new desired speed and, in the left turn, turning with the
scene's probabilities. Cars leave `leave_after` metres into their exit lane, as ours do.
Options: no teleports (`--time-to-teleport -1`), collisions reported and kept (`warn`),
junction collisions checked.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybridhrl.sim.idm import FREE_GAP
from hybridhrl.sim.layout import (
    LEFT_TURN,
    RIGHT_TURN,
    STRAIGHT_INNER,
    STRAIGHT_OUTER,
    route_id,
)
from hybridhrl.sumo import SumoError, libsumo
from hybridhrl.sumo import network as net

CAR_FOLLOWING = {"krauss": "Krauss", "idm": "IDM"}
EGO_ID = "ego"
STEP_LENGTH = 0.1  # [s] must equal EnvParams.dt
DEFAULT_SLOTS = 32  # car slots of the arrays handed to our observation (SUMO may hold fewer)
ONE_YEAR = 3.15e7  # [s] "forever" for a held car's stop
_SUBSCRIBED = ("VAR_POSITION", "VAR_ANGLE", "VAR_SPEED", "VAR_ACCELERATION", "VAR_LANE_ID",
               "VAR_LANEPOSITION")


@dataclass
class CarArrays:
    """SUMO's background cars now, padded to a fixed number of slots (N,) each.

    Poses are of the car's centre: SUMO reports its front bumper and the angle of the chord
    from its back to its front, so the centre is half a length back along that angle.
    """

    route: np.ndarray  # int32 our route id (0 for empty slots)
    x: np.ndarray  # centre [m]
    y: np.ndarray
    heading: np.ndarray  # [rad], counter-clockwise from +x
    speed: np.ndarray  # [m/s]
    accel: np.ndarray  # acceleration in the last step [m/s^2]
    desired_speed: np.ndarray  # [m/s]
    valid: np.ndarray  # bool
    held: np.ndarray  # bool, stands still for the whole episode (the go-straight blocker)
    sumo_reacts: np.ndarray  # bool, SUMO has the ego as this car's leader or junction foe
    overflow: int = 0  # cars in SUMO beyond the slots (the farthest from the ego left out)
    ego: tuple = ()  # the ego's centre x, y [m] and heading [rad] as SUMO has it

    def pack(self) -> np.ndarray:
        """One float32 array (N, len(CAR_COLUMNS)) for the jitted step."""
        return np.stack([getattr(self, c) for c in CAR_COLUMNS], axis=-1).astype(np.float32)

    def rows(self) -> np.ndarray:
        """(M, 4) x, y, heading, speed of the valid cars."""
        m = self.valid
        return np.stack([self.x[m], self.y[m], self.heading[m], self.speed[m]], axis=-1)


CAR_COLUMNS = ("route", "x", "y", "heading", "speed", "accel", "desired_speed", "valid", "held",
               "sumo_reacts")


def sumo_angle(heading) -> float:
    """SUMO angle [deg, clockwise from north] of our heading [rad]."""
    return (90.0 - math.degrees(float(heading))) % 360.0


@dataclass
class _Car:
    rid: int
    held: bool
    desired: float


class SumoWorld:
    """A libsumo simulation of the intersection of `params` (an `EnvParams`).

    libsumo runs one simulation per process: open one SumoWorld at a time (a context
    manager; `close` ends SUMO and removes its files).
    """

    _open = False

    def __init__(self, params, model: str = "krauss", slots: int = DEFAULT_SLOTS,
                 scenario: str = "left_turn"):
        if model not in CAR_FOLLOWING:
            raise ValueError(f"unknown SUMO model {model!r}; choose one of "
                             f"{sorted(CAR_FOLLOWING)}")
        if abs(float(params.dt) - STEP_LENGTH) > 1e-9:
            raise ValueError(f"EnvParams.dt = {params.dt}: the SUMO backend steps "
                             f"{STEP_LENGTH} s")
        if SumoWorld._open:
            raise SumoError("a SUMO simulation is already open in this process (libsumo "
                            "runs one at a time)")
        from hybridhrl.scenarios.base import layout_of

        self.lib = libsumo()
        self.params, self.model, self.slots = params, model, int(slots)
        self.turning = scenario == "left_turn"  # left-turn scenes have turning flows
        self.layout = layout_of(params)
        self.routes = net.route_edges(self.layout)
        r = self.layout.routes
        self._exit_s = np.asarray(r.len_entry + r.len_mid, float)  # exit straight starts [m]
        self._entry_lane = np.asarray(r.entry_lane)  # global incoming-lane id per route
        self.folder = Path(tempfile.mkdtemp(prefix="hybridhrl-sumo-"))
        self.rng = np.random.default_rng(0)
        self.cars_now: dict[str, _Car] = {}
        self.lanes: dict = {}
        self._next_id = 0
        try:
            self.net_file = net.build_network(self.layout, self.folder)
            self.tls_file = net.write_signal_program(self.net_file, params.signal,
                                                     self.folder / "signal.add.xml")
            self.types_file = self._write_types()
            self._start()
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        SumoWorld._open = True

    # ------------------------------------------------------------------ files and start
    def _write_types(self) -> Path:
        p, root = self.params, ET.Element("routes")
        sc = p.scene
        ET.SubElement(root, "vType", id="car", length=f"{float(sc.vehicle_length):g}",
                      width=f"{float(sc.vehicle_width):g}", speedDev="0",
                      carFollowModel=CAR_FOLLOWING[self.model])
        ET.SubElement(root, "vType", id="ego", length=f"{float(p.ego.length):g}",
                      width=f"{float(p.ego.width):g}", speedDev="0", color="1,0,0")
        for e in self.routes:
            ET.SubElement(root, "route", id=net.route_name(e.rid), edges=f"{e.entry} {e.exit}")
            ET.SubElement(root, "route", id=f"x{e.rid}", edges=e.exit)
        path = self.folder / "types.rou.xml"
        net._write(path, root)
        return path

    def _args(self, seed: int, scene_file: Path | None) -> list[str]:
        routes = str(self.types_file) + ("" if scene_file is None else f",{scene_file}")
        return ["-n", str(self.net_file), "-a", str(self.tls_file), "-r", routes,
                "--step-length", f"{STEP_LENGTH}", "--begin", "0", "--seed", str(int(seed)),
                "--time-to-teleport", "-1", "--collision.action", "warn",
                "--collision.check-junctions", "true", "--collision.mingap-factor", "0",
                "--no-step-log", "true", "--no-warnings", "true", "--xml-validation", "never",
                "--duration-log.disable", "true", "--lateral-resolution", "0.1"]

    def _start(self):
        try:
            self.lib.start([net.sumo_binary("sumo"), *self._args(0, None)])
        except self.lib.TraCIException as e:
            raise SumoError(f"SUMO did not start: {e}") from None
        self.lib.trafficlight.setProgram(net.JUNCTION, net.TLS_PROGRAM)
        self._lane_table()

    def _lane_table(self):
        """For each route: [(SUMO lane id, start along the route [m], length [m])] of its
        in-lane, internal lanes and out-lane (front-bumper arc length)."""
        lane = self.lib.lane
        for e in self.routes:
            first, last = f"{e.entry}_{e.entry_lane}", f"{e.exit}_{e.exit_lane}"
            # getLinks rows: (to lane, prio, open, foe, via internal lane, state, dir, length)
            via = next(lk[4] for lk in lane.getLinks(first) if lk[0] == last)
            chain = [first]
            while via:
                chain.append(via)
                via = next(lk[4] for lk in lane.getLinks(via) if lk[0] == last)
            chain.append(last)
            starts, s = [], 0.0
            for lid in chain:
                starts.append((lid, s, lane.getLength(lid)))
                s += lane.getLength(lid)
            self.lanes[e.rid] = starts

    def lane_shapes(self, rid: int) -> list[np.ndarray]:
        """The SUMO lane centre lines (P, 2) along route `rid`, in order."""
        return [np.asarray(self.lib.lane.getShape(lid), float) for lid, _, _ in self.lanes[rid]]

    # ------------------------------------------------------------------ episodes
    def reset(self, ego, veh, task, seed: int) -> None:
        """Load a fresh simulation holding our scene: `ego` (`EgoState`) and `veh`
        (`Vehicles`) as numpy-convertible pytrees of one scene, `task` its `Task`; `seed`
        seeds SUMO's and our entry draws."""
        del task
        self.rng = np.random.default_rng(int(seed))
        self.cars_now, self._next_id = {}, 0
        scene_file, junction = self._write_scene(ego, veh)
        try:
            self.lib.simulation.load(self._args(int(seed) % (2**31 - 1), scene_file))
            self.lib.trafficlight.setProgram(net.JUNCTION, net.TLS_PROGRAM)
            self.lib.simulationStep()  # inserts the scene's cars at SUMO time dt
            for vid, lane_id, pos in junction:
                self.lib.vehicle.moveTo(vid, lane_id, pos)
            self.lib.vehicle.setSpeedMode(EGO_ID, 0)
            self.lib.vehicle.setLaneChangeMode(EGO_ID, 0)
            for vid, car in self.cars_now.items():
                self.lib.vehicle.setLaneChangeMode(vid, 0)
                if car.held:
                    self.lib.vehicle.setSpeed(vid, 0.0)
            for vid in [EGO_ID, *self.cars_now]:
                self._subscribe(vid)
        except self.lib.TraCIException as e:
            raise SumoError(f"SUMO refused the scene: {e}") from None
        self._init_lanes(veh)
        self._rears = self._lane_rears(self.lib.vehicle.getAllSubscriptionResults())

    def _subscribe(self, vid: str):
        c = self.lib.constants
        self.lib.vehicle.subscribe(vid, [getattr(c, name) for name in _SUBSCRIBED])

    def _place(self, rid: int, s_front: float):
        """Where a car whose front bumper is at arc length `s_front` of route `rid` goes:
        ('entry' | 'exit', position on that edge) or ('junction', internal lane, position)."""
        table = self.lanes[rid]
        lid0, _, len0 = table[0]
        lid1, s1, _ = table[-1]
        if s_front <= len0:
            return ("entry", s_front)
        if s_front >= s1:
            return ("exit", s_front - s1)
        for lid, start, length in table[1:-1]:
            if s_front <= start + length:
                return ("junction", lid, s_front - start)
        return ("exit", 0.0)

    def _leave_pos(self, rid: int) -> float:
        """Front-bumper position on the out-edge where a car of `rid` leaves the scene."""
        s_leave = self._exit_s[rid] + float(self.params.traffic.leave_after)
        return s_leave + 0.5 * float(self.params.scene.vehicle_length) - self.lanes[rid][-1][1]

    def _write_scene(self, ego, veh):
        """The episode's route file: the ego and every valid car of the scene, inserted at
        time 0 where they are (no insertion checks: our scene is already consistent)."""
        root = ET.Element("routes")
        length = np.asarray(veh.length, float)
        junction = []
        e = self.routes[self._ego_route(ego)]
        ego_front = self._front(ego)
        ET.SubElement(root, "vehicle", id=EGO_ID, type="ego", route=net.route_name(e.rid),
                      depart="0", departLane=str(self._ego_lane(ego)),
                      departPos=f"{ego_front:.3f}", departSpeed=f"{float(ego.speed):.3f}",
                      insertionChecks="none")
        for i in np.flatnonzero(np.asarray(veh.valid)):
            rid = int(np.asarray(veh.route)[i])
            s_front = float(np.asarray(veh.s)[i]) + 0.5 * length[i]
            leave = self._leave_pos(rid)
            where = self._place(rid, s_front)
            if where[0] == "exit" and where[1] >= leave:
                continue  # about to leave: our world drops it this step
            vid = self._new_id()
            held = bool(np.asarray(veh.held)[i])
            desired = float(np.asarray(veh.desired_speed)[i])
            self.cars_now[vid] = _Car(rid=rid, held=held, desired=desired)
            r = self.routes[rid]
            on_exit = where[0] == "exit"
            pos = where[1] if where[0] != "junction" else self.lanes[rid][0][2]
            if where[0] == "junction":
                junction.append((vid, where[1], where[2]))
            ET.SubElement(root, "vehicle", id=vid, type="car",
                          route=(f"x{rid}" if on_exit else net.route_name(rid)), depart="0",
                          departLane=str(r.exit_lane if on_exit else r.entry_lane),
                          departPos=f"{pos:.3f}",
                          departSpeed=f"{float(np.asarray(veh.speed)[i]):.3f}",
                          speedFactor=f"{max(desired, 0.1) / net.SPEED_LIMIT:.4f}",
                          arrivalPos=f"{leave:.3f}", insertionChecks="none")
        path = self.folder / "scene.rou.xml"
        net._write(path, root)
        return path, junction

    def _new_id(self) -> str:
        self._next_id += 1
        return f"c{self._next_id}"

    def _ego_route(self, ego) -> int:
        from hybridhrl.scenarios.left_turn import EGO_ROUTE

        if self.turning:
            return EGO_ROUTE
        return route_id(0, STRAIGHT_INNER)  # go straight: S_in -> N_out, either lane

    def _ego_lane(self, ego) -> int:
        w = float(self.layout.lane_width)
        lane = 0 if abs(float(ego.x) - 0.5 * w) <= abs(float(ego.x) - 1.5 * w) else 1
        return net.sumo_lane(lane)

    def _front(self, ego) -> float:
        """The ego's front bumper as arc length along its in-edge [m] (reset: on the south
        arm, heading north)."""
        return float(ego.y) + float(self.layout.arm_length) + 0.5 * float(
            self.params.ego.length)

    # ------------------------------------------------------------------ entries
    def _init_lanes(self, veh):
        """Which incoming lanes take new cars (those whose scene cars recycle) and the entry
        gap each waits for next."""
        rec = np.asarray(veh.recycle)
        entry = self._entry_lane[np.asarray(veh.route)]
        self.entry_lanes = sorted({int(x) for x in entry[rec]})
        self.gap_next = {lane: self._draw_gap() for lane in self.entry_lanes}

    def _draw_gap(self) -> float:
        t = self.params.traffic
        lo, mean = float(t.entry_gap_min), float(t.entry_gap_mean)
        return lo + self.rng.exponential(max(mean - lo, 1e-6))

    def _draw_route(self, lane_global: int) -> int:
        arm, lane = divmod(lane_global, 2)
        sc = self.params.scene
        if lane == 0:
            turn = self.turning and self.rng.random() < float(sc.turn_left_prob)
            return route_id(arm, LEFT_TURN if turn else STRAIGHT_INNER)
        turn = self.turning and self.rng.random() < float(sc.turn_right_prob)
        return route_id(arm, RIGHT_TURN if turn else STRAIGHT_OUTER)

    def _draw_desired(self) -> float:
        from hybridhrl.sim.drivers import desired_speed_bounds

        lo, hi = desired_speed_bounds(self.params.traffic.drivers)
        return float(lo) + self.rng.random() * (float(hi) - float(lo))

    def _enter(self, rear_by_lane: dict[int, float]):
        """Add a car at each recycling lane whose last car is its entry gap ahead."""
        length = float(self.params.scene.vehicle_length)
        for lane in self.entry_lanes:
            # An empty lane is FREE_GAP clear, as in `sim.traffic.reenter`.
            rear = rear_by_lane.get(lane, FREE_GAP)
            if rear - length < self.gap_next[lane]:
                continue
            rid = self._draw_route(lane)
            desired = self._draw_desired()
            vid = self._new_id()
            r = self.routes[rid]
            v = self.lib.vehicle
            v.add(vid, net.route_name(rid), typeID="car", depart="now",
                  departLane=str(r.entry_lane), departPos="base", departSpeed="max",
                  arrivalPos=f"{self._leave_pos(rid):.3f}")
            v.setSpeedFactor(vid, desired / net.SPEED_LIMIT)
            v.setLaneChangeMode(vid, 0)
            self._subscribe(vid)
            self.cars_now[vid] = _Car(rid=rid, held=False, desired=desired)
            self.gap_next[lane] = self._draw_gap()

    # ------------------------------------------------------------------ stepping
    def step(self, pose) -> None:
        """Place the ego (`pose`: its centre x, y [m], heading [rad], speed [m/s]) and advance
        SUMO one step."""
        x, y, h, speed = (float(a) for a in pose[:4])
        half = 0.5 * float(self.params.ego.length)
        v = self.lib.vehicle
        try:
            v.moveToXY(EGO_ID, "", -1, x + half * math.cos(h), y + half * math.sin(h),
                       sumo_angle(h), 1)
            v.setSpeed(EGO_ID, speed)
            self._enter(self._rears)
            self.lib.simulationStep()
        except self.lib.TraCIException as e:
            raise SumoError(f"SUMO step failed: {e}") from None
        for vid in self.lib.simulation.getArrivedIDList():
            self.cars_now.pop(vid, None)

    def _lane_rears(self, res) -> dict[int, float]:
        """Rear-bumper position of the last car in each incoming lane [m from the arm end],
        from the subscription results `res`; the ego counts as the last car of a lane it
        occupies (as in `hybridhrl.sim.traffic.reenter`)."""
        c = self.lib.constants
        out: dict[int, float] = {}
        lengths = {EGO_ID: float(self.params.ego.length)}
        for vid, d in res.items():
            lane_id = d[c.VAR_LANE_ID]
            if "_in_" not in lane_id or lane_id.startswith(":"):
                continue
            arm = net.ARM_NAMES.index(lane_id[0])
            lane = 2 * arm + (1 - int(lane_id.rsplit("_", 1)[1]))
            length = lengths.get(vid, float(self.params.scene.vehicle_length))
            out[lane] = min(out.get(lane, math.inf), d[c.VAR_LANEPOSITION] - length)
        for vid, car in self.cars_now.items():
            if vid not in res:  # added, not yet inserted: its lane waits for it
                out[int(self._entry_lane[car.rid])] = -math.inf
        return out

    def cars(self, pose=None) -> CarArrays:
        """SUMO's background cars now (`slots` of them; the nearest to the ego `pose`, its
        x and y first, when there are more)."""
        res = self.lib.vehicle.getAllSubscriptionResults()
        self._rears = self._lane_rears(res)
        c = self.lib.constants
        ids = [vid for vid in self.cars_now if vid in res]
        n = self.slots
        length = float(self.params.scene.vehicle_length)
        rows = []
        for vid in ids:
            d = res[vid]
            fx, fy = d[c.VAR_POSITION]
            h = math.radians(90.0 - d[c.VAR_ANGLE])
            x, y = fx - 0.5 * length * math.cos(h), fy - 0.5 * length * math.sin(h)
            rows.append((vid, x, y, h, d[c.VAR_SPEED], d[c.VAR_ACCELERATION]))
        fx, fy = res[EGO_ID][c.VAR_POSITION]
        h = math.radians(90.0 - res[EGO_ID][c.VAR_ANGLE])
        half = 0.5 * float(self.params.ego.length)
        ego_sumo = (fx - half * math.cos(h), fy - half * math.sin(h), h)
        overflow = max(0, len(rows) - n)
        if overflow and pose is not None:
            ex, ey = float(pose[0]), float(pose[1])
            rows.sort(key=lambda r: (r[1] - ex) ** 2 + (r[2] - ey) ** 2)
        rows = rows[:n]
        out = CarArrays(
            route=np.zeros(n, np.int32), x=np.zeros(n, np.float32), y=np.zeros(n, np.float32),
            heading=np.zeros(n, np.float32), speed=np.zeros(n, np.float32),
            accel=np.zeros(n, np.float32), desired_speed=np.zeros(n, np.float32),
            valid=np.zeros(n, bool), held=np.zeros(n, bool), sumo_reacts=np.zeros(n, bool),
            overflow=overflow, ego=ego_sumo)
        for k, (vid, x, y, h, v, a) in enumerate(rows):
            car = self.cars_now[vid]
            out.route[k], out.x[k], out.y[k], out.heading[k] = car.rid, x, y, h
            out.speed[k], out.accel[k], out.desired_speed[k] = v, a, car.desired
            out.valid[k], out.held[k] = True, car.held
            if a < 0.0:
                out.sumo_reacts[k] = self._reacts_to_ego(vid)
        return out

    def _reacts_to_ego(self, vid: str) -> bool:
        """Whether SUMO has the ego as the leader of car `vid` or as a foe on the junction
        ahead of it (called for braking cars only)."""
        v = self.lib.vehicle
        leader = v.getLeader(vid, 0.0)
        if leader and leader[0] == EGO_ID:
            return True
        return any(f[0] == EGO_ID for f in v.getJunctionFoes(vid, 50.0))

    def collisions(self) -> list[tuple[str, str]]:
        """Collisions SUMO reported in the last step, as (collider, victim) ids."""
        return [(col.collider, col.victim) for col in self.lib.simulation.getCollisions()]

    def ego_lane(self) -> str:
        return self.lib.vehicle.getLaneID(EGO_ID)

    def close(self):
        if SumoWorld._open:
            with contextlib.suppress(Exception):  # a broken SUMO must not mask the error
                self.lib.close()
            SumoWorld._open = False
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

