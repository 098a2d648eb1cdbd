"""Cross-field checks of a plant file: the network its elements form and the blocks they need.

Called by :func:`throttlectl.plant.spec.parse_plant` once every field has been read; each error
names the file and the field (:class:`~throttlectl.errors.PlantFileError`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from throttlectl.errors import PlantFileError
from throttlectl.plant.spec_network import GROUND

if TYPE_CHECKING:  # annotations only: plant.spec calls this module while it parses
    from throttlectl.plant.spec import PlantSpec


def check_consistency(spec: PlantSpec, source: str) -> None:
    """Cross-field checks: connectivity, massless nodes, the blocks the elements rely on."""
    node_names = [n.name for n in spec.nodes]
    # Connectivity (ground counts as a node so that fixed-base systems are fine).
    adjacency: dict[str, set[str]] = {n: set() for n in node_names + [GROUND]}
    for el in spec.elements:
        a, b = el.nodes
        adjacency[a].add(b)
        adjacency[b].add(a)
    start = spec.engine_node
    reached, stack = {start}, [start]
    while stack:
        for nxt in adjacency[stack.pop()]:
            if nxt not in reached:
                reached.add(nxt)
                stack.append(nxt)
    unreached = [n for n in node_names if n not in reached]
    if unreached:
        raise PlantFileError(source, "elements", "the network is disconnected: no path from the "
                             f"engine node to {', '.join(map(repr, unreached))}")
    _check_massless_nodes(spec, source)
    has_contact = any(e.type == "tire_contact" for e in spec.elements)
    vehicle_node = spec.vehicle_node
    if vehicle_node is not None and spec.vehicle is None:
        raise PlantFileError(source, "vehicle", "a node has role = 'vehicle' but the [vehicle] "
                             "block is missing")
    if has_contact:
        if spec.tire is None:
            raise PlantFileError(source, "tire", "tire_contact elements need the [tire] block")
        if spec.vehicle is None:
            raise PlantFileError(source, "vehicle", "tire_contact elements need the [vehicle] block")
        for i, el in enumerate(spec.elements):
            if el.type == "tire_contact" and vehicle_node not in el.nodes:
                raise PlantFileError(source, f"elements[{i}].nodes", "a tire contact must end on "
                                     "the node with role = 'vehicle'")
    uses_gearbox = any("gearbox" in f for f in spec.shafts.values())
    if uses_gearbox and spec.gear is not None and spec.gear > len(spec.gearbox_ratios):
        raise PlantFileError(source, "operating_point.gear", f"gear {spec.gear} is outside the "
                             f"gear table (1..{len(spec.gearbox_ratios)})")


def _check_massless_nodes(spec: PlantSpec, source: str) -> None:
    """The massless nodes' speeds must follow from Eq. 31.52, second row.

    ``C_22 v_2 = -(C_21 v_1 + K_21 x_1 + K_22 x_2)`` fixes the massless nodes' speeds only if
    ``C_22`` is invertible. ``C_22`` is the damper network's Laplacian restricted to the massless
    nodes, with the nodes that have inertia and the ground as its boundary: it is invertible
    exactly when every group of massless nodes joined by dampers is tied by at least one damper to
    a node with inertia or to the ground. A tire contact is a spring on its tread side (its slip
    damper ends on the vehicle node, through its own slip node), so it ties nothing.
    """
    node_names = [n.name for n in spec.nodes]
    massless = [n.name for n in spec.nodes if n.massless]
    dampers = [e for e in spec.elements if e.damping > 0]
    grouped: set[str] = set()
    for start in massless:
        if start in grouped:
            continue
        group, stack, anchored = {start}, [start], False
        while stack:
            node = stack.pop()
            for el in dampers:
                if node not in el.nodes:
                    continue
                other = el.nodes[1] if el.nodes[0] == node else el.nodes[0]
                if other not in massless:
                    anchored = True
                elif other not in group:
                    group.add(other)
                    stack.append(other)
        grouped |= group
        if anchored:
            continue
        where = f"nodes[{node_names.index(start)}]"
        if len(group) == 1:
            raise PlantFileError(source, where, f"massless node {start!r} is touched by no damper"
                                 " (a tire contact damps only its vehicle side): its equation "
                                 "(Eq. 31.52, second row) would be singular")
        names = ", ".join(repr(n) for n in node_names if n in group)
        joining = ", ".join(repr(e.name) for e in dampers if set(e.nodes) & group)
        raise PlantFileError(source, where, f"massless nodes {names} are joined by dampers "
                             f"({joining}) only to one another: no damper ties them to a node "
                             "with inertia or to the ground, so their speeds are undetermined "
                             "(Eq. 31.52: C_22 is singular); add such a damper or give one of "
                             "them inertia_kgm2")
