"""One adapter per peer tracer, all with the same small interface:

``Peer(vertices, faces)`` builds (``build_seconds``), ``peer.trace(origins, directions)``
returns a ``bbh.Hits`` (t inf / prim -1 on a miss), and ``peer.name`` labels it.
"""
