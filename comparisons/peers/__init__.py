"""One adapter per peer tracer, all with the same small interface:

``Peer(vertices, faces)`` builds (``build_seconds``), ``peer.trace(origins, directions, tmin=None,
tmax=None)`` returns a ``bbh.Hits`` (t inf / prim -1 on a miss), and ``peer.name`` labels it.

Peers without a ray tmin get it the way their users do it (``ray_range``): the origin moves to
o + tmin d and t is reported from the original origin again.
"""
