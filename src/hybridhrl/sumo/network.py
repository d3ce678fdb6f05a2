"""Our intersection as a SUMO network, built by SUMO's own netconvert from plain XML files.

Naming: arm ``a`` (0 south, 1 east, 2 north, 3 west, as in `hybridhrl.sim.layout`) has the
edges ``{S,E,N,W}_in`` (towards the centre) and ``{S,E,N,W}_out``, two lanes of
`lane_width` each. SUMO numbers lanes from the right, so our inner lane (index 0) is SUMO lane
1 and our outer lane is SUMO lane 0. Our route ``r`` (`route_id(arm, kind)`) is the SUMO route
``r{r}``: the arm's in-edge, one connection through the junction, the exit arm's out-edge.

Geometry: the junction ``C`` is the square inside the four stop lines (half size
`layout.stop_line`, a custom node shape), so each in-lane ends at its stop line and each
out-lane starts the same distance out. Every connection's internal lane gets a custom shape
sampled from our closed-form route between the stop line and the exit, so SUMO's lane
centres are ours (tests/sumo/test_network.py measures the distance along all 16 routes).
The signal program comes from `SignalParams` (north-south green with permissive left turns by
default) in an additional file; the net is written with `--offset.disable-normalization`, so
SUMO's coordinates are our frame.
"""

from __future__ import annotations

import math
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybridhrl.sim.layout import (
    NUM_ARMS,
    NUM_ROUTES,
    Layout,
    jax_tree_take,
    pose_on_route,
)
from hybridhrl.sim.signal import SignalParams
from hybridhrl.sumo import SumoError, sumo_binary

ARM_NAMES = ("S", "E", "N", "W")
JUNCTION = "C"
TLS_PROGRAM = "hybridhrl"
SPEED_LIMIT = 13.89  # [m/s] lane speed (50 km/h); each car's desired speed is its speedFactor
SHAPE_STEP = 0.25  # [m] spacing of the points of a connection's shape (arc sagitta < 1 mm)
PRECISION = 4  # decimals of the coordinates netconvert writes
NS_ARMS = (0, 2)  # south and north: green first in the cycle


def in_edge(arm: int) -> str:
    return f"{ARM_NAMES[arm]}_in"


def out_edge(arm: int) -> str:
    return f"{ARM_NAMES[arm]}_out"


def sumo_lane(lane: int) -> int:
    """SUMO lane index (from the right) of our lane index (0 inner, 1 outer)."""
    return 1 - int(lane)


def route_name(rid: int) -> str:
    return f"r{int(rid)}"


@dataclass(frozen=True)
class RouteEdges:
    """One of our routes in SUMO terms."""

    rid: int
    entry: str  # in-edge id
    exit: str  # out-edge id
    entry_lane: int  # SUMO lane index on the in-edge
    exit_lane: int  # SUMO lane index on the out-edge


def route_edges(layout: Layout) -> list[RouteEdges]:
    """All NUM_ROUTES routes as SUMO edges and lanes, index = our route id."""
    r = layout.routes
    entry = np.asarray(r.entry_lane)
    exit_ = np.asarray(r.exit_lane)
    return [RouteEdges(rid=i, entry=in_edge(entry[i] // 2), exit=out_edge(exit_[i] // 2),
                       entry_lane=sumo_lane(entry[i] % 2), exit_lane=sumo_lane(exit_[i] % 2))
            for i in range(NUM_ROUTES)]


def stop_line_s(layout: Layout) -> float:
    """Arc length of every route's stop line (the end of its in-lane) [m]."""
    return float(layout.arm_length - layout.stop_line)


def exit_start_s(layout: Layout, rid: int) -> float:
    """Arc length where route `rid` leaves the junction (the start of its out-lane) [m]."""
    r = jax_tree_take(layout.routes, rid)
    return float(r.len_entry + r.len_mid + (layout.stop_line - layout.box_half))


def connection_shape(layout: Layout, rid: int) -> np.ndarray:
    """(P, 2) points of route `rid` from its stop line to the start of its out-lane."""
    s0, s1 = stop_line_s(layout), exit_start_s(layout, rid)
    n = max(2, int(math.ceil((s1 - s0) / SHAPE_STEP)) + 1)
    x, y, _ = pose_on_route(layout.routes, np.int32(rid), np.linspace(s0, s1, n))
    return np.stack([np.asarray(x), np.asarray(y)], axis=-1)


def _points(xy) -> str:
    return " ".join(f"{x:.{PRECISION}f},{y:.{PRECISION}f}" for x, y in np.asarray(xy))


def _write(path: Path, root: ET.Element) -> None:
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)


def plain_files(layout: Layout, folder: Path) -> dict[str, Path]:
    """Write the node, edge and connection files of our intersection into `folder`."""
    a_len, sl = float(layout.arm_length), float(layout.stop_line)
    w = float(layout.lane_width)
    nodes = ET.Element("nodes")
    ET.SubElement(nodes, "node", id=JUNCTION, x="0", y="0", type="traffic_light",
                  shape=_points([(sl, -sl), (sl, sl), (-sl, sl), (-sl, -sl)]))
    edges = ET.Element("edges")
    for arm in range(NUM_ARMS):
        angle = arm * math.pi / 2  # the south arm's end (0, -A) rotated
        ET.SubElement(nodes, "node", id=ARM_NAMES[arm], type="dead_end",
                      x=f"{a_len * math.sin(angle):.{PRECISION}f}",
                      y=f"{-a_len * math.cos(angle):.{PRECISION}f}")
        for eid, frm, to in ((in_edge(arm), ARM_NAMES[arm], JUNCTION),
                             (out_edge(arm), JUNCTION, ARM_NAMES[arm])):
            ET.SubElement(edges, "edge", id=eid, to=to, numLanes="2", width=f"{w:g}",
                          speed=f"{SPEED_LIMIT:g}", spreadType="right", **{"from": frm})
    cons = ET.Element("connections")
    for e in route_edges(layout):
        ET.SubElement(cons, "connection", to=e.exit, fromLane=str(e.entry_lane),
                      toLane=str(e.exit_lane), shape=_points(connection_shape(layout, e.rid)),
                      **{"from": e.entry})
    files = {"nodes": folder / "net.nod.xml", "edges": folder / "net.edg.xml",
             "connections": folder / "net.con.xml"}
    for key, root in (("nodes", nodes), ("edges", edges), ("connections", cons)):
        _write(files[key], root)
    return files


def run_tool(args: list[str], what: str) -> str:
    """Run a SUMO tool; SumoError with its first error line when it fails."""
    try:
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise SumoError(f"{what} failed: {e}") from None
    if done.returncode != 0:
        lines = [ln for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
        first = next((ln for ln in lines if "rror" in ln), lines[0] if lines else "no output")
        raise SumoError(f"{what} failed: {first.strip()}")
    return done.stdout + done.stderr


def build_network(layout: Layout, folder) -> Path:
    """netconvert our intersection into `folder`/net.net.xml; returns its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = plain_files(layout, folder)
    net = folder / "net.net.xml"
    run_tool([sumo_binary("netconvert"), "--node-files", str(files["nodes"]),
              "--edge-files", str(files["edges"]), "--connection-files",
              str(files["connections"]), "--output-file", str(net),
              "--offset.disable-normalization", "true", "--no-turnarounds", "true",
              "--precision", str(PRECISION), "--tls.default-type", "static",
              "--no-warnings", "true"], "netconvert")
    return net


def signal_links(net: Path) -> list[tuple[int, bool]]:
    """(arm of the in-edge, is a left turn) of every signal link, by link index."""
    root = ET.parse(net).getroot()
    arms = {in_edge(a): a for a in range(NUM_ARMS)}
    links = {}
    for c in root.iter("connection"):
        if c.get("tl") == JUNCTION:
            links[int(c.get("linkIndex"))] = (arms[c.get("from")], c.get("dir") == "l")
    return [links[i] for i in range(len(links))]


def signal_phases(links, p: SignalParams) -> list[tuple[float, str]]:
    """(duration [s], SUMO state string) of the cycle of `hybridhrl.sim.signal.arm_signals`:
    NS green, NS yellow, all red, EW green, EW yellow, all red (phases of zero length left
    out). Green is 'G' (priority), 'g' for a left turn (permissive: yields to oncoming)."""

    def state(ns: str, ew: str) -> str:
        out = []
        for arm, left in links:
            c = ns if arm in NS_ARMS else ew
            out.append("g" if (c == "G" and left) else c)
        return "".join(out)

    phases = [(p.ns_green, state("G", "r")), (p.ns_yellow, state("y", "r")),
              (p.all_red, state("r", "r")), (p.ew_green, state("r", "G")),
              (p.ew_yellow, state("r", "y")), (p.all_red, state("r", "r"))]
    return [(float(d), s) for d, s in phases if float(d) > 0.0]


def write_signal_program(net: Path, p: SignalParams, path: Path) -> Path:
    """An additional file with our signal cycle as the junction's program."""
    root = ET.Element("additional")
    cycle = sum(d for d, _ in signal_phases(signal_links(net), p))
    # SUMO runs a static program at (t + offset') mod cycle with offset' = -offset.
    tl = ET.SubElement(root, "tlLogic", id=JUNCTION, type="static", programID=TLS_PROGRAM,
                       offset=f"{(-float(p.offset)) % cycle:g}")
    for duration, st in signal_phases(signal_links(net), p):
        ET.SubElement(tl, "phase", duration=f"{duration:g}", state=st)
    _write(path, root)
    return path
