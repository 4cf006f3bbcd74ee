"""The Drake diagram of one trial: the robot as one discrete LeafSystem plus SceneGraph.

``RobotSystem`` steps ``RobotCore`` from a single periodic discrete update (the plant rate;
the slower tasks run on counters inside it) and publishes the true pose as discrete state.
It is a SceneGraph geometry source: the robot body is a box (footprint x height) on a
frame posed from that state, the facility solids are anchored boxes and cylinders with
their real height ranges, so a 3-D SceneGraph signed-distance query gives contact and
clearance (an overhang the 2-D LiDAR cannot see still collides with a tall robot).
"""

from __future__ import annotations

import math

from isoplan.backends.drake.model import RobotCore
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    ProximityProperties,
    QueryObject,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

CLEARANCE_RANGE = 2.0
"""m: solids farther than this from the robot are left out of the clearance query."""


class RobotSystem(LeafSystem):
    """The whole robot (plant, sensors, localisation, controller) as one discrete system."""

    def __init__(self, core: RobotCore, scene_graph: SceneGraph, height: float) -> None:
        super().__init__()
        self.core = core
        self._state = self.DeclareDiscreteState(
            BasicVector([core.x, core.y, core.th, core.v, core.om])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(core.dt, 0.0, self._update)
        self._source = scene_graph.RegisterSource("isoplan_robot")
        self._frame = scene_graph.RegisterFrame(self._source, GeometryFrame("robot"))
        body = scene_graph.RegisterGeometry(
            self._source,
            self._frame,
            GeometryInstance(
                RigidTransform([0.0, 0.0, height / 2.0]),
                Box(core.length, core.width, height),
                "robot_body",
            ),
        )
        scene_graph.AssignRole(self._source, body, ProximityProperties())
        self._owner: dict[object, int] = {}
        for i, s in enumerate(core.world.solids):
            h = max(s.z_max - s.z_min, 1e-3)
            pose = RigidTransform(
                RollPitchYaw(0.0, 0.0, math.radians(s.theta_deg)),
                [s.x, s.y, s.z_min + h / 2.0],
            )
            shape = (
                Cylinder(s.length / 2.0, h)
                if s.kind == "cylinder"
                else Box(s.length, max(s.width, 1e-3), h)
            )
            gid = scene_graph.RegisterAnchoredGeometry(
                self._source, GeometryInstance(pose, shape, s.id)
            )
            scene_graph.AssignRole(self._source, gid, ProximityProperties())
            self._owner[gid] = i
        self._pose_port = self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc_pose,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._query_port = self.DeclareAbstractInputPort(
            "geometry_query", AbstractValue.Make(QueryObject())
        )
        self.DeclareStateOutputPort("state", self._state)

    @property
    def source_id(self) -> object:
        return self._source

    def pose_port(self):  # noqa: ANN201 - pydrake port type
        return self._pose_port

    def query_port(self):  # noqa: ANN201 - pydrake port type
        return self._query_port

    def _calc_pose(self, context, output) -> None:  # noqa: ANN001 - pydrake callback
        x, y, th = context.get_discrete_state(self._state).value()[:3]
        output.get_mutable_value().set_value(
            self._frame, RigidTransform(RollPitchYaw(0.0, 0.0, th), [x, y, 0.0])
        )

    def _update(self, context, discrete_state) -> None:  # noqa: ANN001 - pydrake callback
        core = self.core
        if core.finished:
            return
        if core.contact_due():
            query = self._query_port.Eval(context)
            pairs = query.ComputeSignedDistancePairwiseClosestPoints(CLEARANCE_RANGE)
            owner = self._owner
            found = []
            for p in pairs:
                i = owner.get(p.id_A, owner.get(p.id_B))
                if i is not None:
                    found.append((i, p.distance))
            core.report_distances(found)
        core.tick()
        if core.contact_due():
            # Publish the pose only when SceneGraph is queried next (saves ~4 us a step).
            discrete_state.get_mutable_vector(self._state).SetFromVector(
                [core.x, core.y, core.th, core.v, core.om]
            )


def build_simulator(core: RobotCore, height: float) -> tuple[Simulator, RobotSystem]:
    """Diagram (RobotSystem <-> SceneGraph) and an initialised Simulator at t = 0."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = builder.AddSystem(RobotSystem(core, scene_graph, height))
    builder.Connect(robot.pose_port(), scene_graph.get_source_pose_port(robot.source_id))
    builder.Connect(scene_graph.get_query_output_port(), robot.query_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    return simulator, robot


def run(
    core: RobotCore, height: float, time_limit: float, wall_deadline: float | None
) -> Simulator:
    """Simulate until the core finishes, the time limit (simulated s) or the wall deadline."""
    import time

    simulator, _ = build_simulator(core, height)
    chunk = 1.0
    t = 0.0
    while not core.finished and t < time_limit:
        t = min(time_limit, t + chunk)
        simulator.AdvanceTo(t)
        if wall_deadline is not None and time.monotonic() > wall_deadline:
            break
    return simulator
