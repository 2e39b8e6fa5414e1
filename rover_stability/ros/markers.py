"""/stability/markers: results/markers.py's plain marker values as a visualization_msgs/MarkerArray.

Conversion only (the content, namespaces, ids and colours are defined in results/markers.py).
"""
from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from rover_stability.results.markers import MarkerValues
from rover_stability.results.messages import NODE_OWN_TOPICS

#: Topic of the markers (docs/reference.md, Topics; defined in results/messages.NODE_OWN_TOPICS).
MARKERS_TOPIC = NODE_OWN_TOPICS["markers"][0]


def marker_array(values: Sequence[MarkerValues], stamp: Time, frame_id: str) -> MarkerArray:
    """One MarkerArray from the cycle's marker values, every marker with the same header."""
    header = Header(stamp=stamp, frame_id=frame_id)
    markers = []
    for v in values:
        m = Marker(header=header, ns=v.ns, id=v.id, type=v.type, action=v.action, text=v.text,
                   frame_locked=False)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = v.position
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = v.scale
        m.color = ColorRGBA(r=v.color[0], g=v.color[1], b=v.color[2], a=v.color[3])
        m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in v.points]
        markers.append(m)
    return MarkerArray(markers=markers)
