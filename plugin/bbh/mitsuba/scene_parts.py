"""What a loaded mi.Scene is made of, as far as the BBH plugin cares: meshes (into the BBH),
analytic shapes (Mitsuba's own routines), emitters (shadow rays); and the parts the plugin
cannot render, refused with an error naming them."""
from __future__ import annotations

from dataclasses import dataclass, field

# Mitsuba shape classes that hold other shapes; the BBH sees world-space triangles only.
_INSTANCING_CLASSES = ("Instance", "ShapeGroup")
# A scene's own bbh shapes report is_mesh() (so that Mitsuba's projective integrators treat
# them as meshes) but have no mesh buffers: they are traced by their own routine, as analytic
# shapes are.
BBH_SHAPE_CLASS = "BBHShape"


@dataclass
class ScenePieces:
    meshes: list = field(default_factory=list)      # (index in scene.shapes_dr(), mi.Mesh)
    analytic: list = field(default_factory=list)    # (index, mi.Shape) of non-mesh shapes
    emitter_count: int = 0
    triangle_count: int = 0

    @property
    def needs_shadow_rays(self) -> bool:
        # Next-event estimation needs something to sample and something that can block it.
        return self.emitter_count > 0 and bool(self.meshes or self.analytic)

    def describe(self) -> dict:
        return {"meshes": len(self.meshes), "triangles": self.triangle_count,
                "analytic_shapes": [s.class_name() for _, s in self.analytic],
                "emitters": self.emitter_count}


def _shape_label(shape) -> str:
    sid = shape.id()
    return f"{shape.class_name()} '{sid}'" if sid else shape.class_name()


def _check_traceable(shape, label: str) -> None:
    """The bbh_* integrators trace an analytic shape with its own ray_intersect_preliminary;
    Mitsuba's curves (bsplinecurve, linearcurve) have none outside Embree and OptiX. Probed on
    a one-lane ray (nothing is evaluated), refused with an error naming the shape."""
    import mitsuba as mi

    ray = mi.Ray3f(mi.Point3f(0.0, 0.0, 0.0), mi.Vector3f(0.0, 0.0, 1.0))
    try:
        shape.ray_intersect_preliminary(ray)
    except RuntimeError as e:
        if "not implemented" not in str(e):
            raise
        raise ValueError(f"shape {label}: the bbh_* integrators cannot trace it (Mitsuba intersects this shape "
                         "type only inside Embree/OptiX); render it with Mitsuba's own integrators (bbh render "
                         "without --integrator bbh_*)") from None


def scene_pieces(scene) -> ScenePieces:
    """Sorts the scene's shapes; ValueError for instancing and participating media."""
    pieces = ScenePieces(emitter_count=len(scene.emitters()))
    for index, shape in enumerate(scene.shapes()):
        label = _shape_label(shape)
        if shape.class_name() in _INSTANCING_CLASSES:
            raise ValueError(f"shape {label}: instancing (shapegroup/instance) is not supported by the BBH "
                             "plugin yet; flatten the instances into meshes")
        for side in ("interior", "exterior"):
            if getattr(shape, f"{side}_medium")() is not None:
                raise ValueError(f"shape {label}: participating media ({side} medium) are not supported by the "
                                 "BBH integrators (surfaces only); remove the medium or use Mitsuba's volpath")
        if shape.class_name() == BBH_SHAPE_CLASS and shape.primitive_count() == 0:
            continue  # a group's member: the group (an analytic shape here) traces its triangles
        if shape.is_mesh() and shape.class_name() != BBH_SHAPE_CLASS:
            pieces.meshes.append((index, shape))
            pieces.triangle_count += shape.face_count()
        else:
            _check_traceable(shape, label)
            pieces.analytic.append((index, shape))
    for sensor in scene.sensors():
        if sensor.get_medium() is not None:
            raise ValueError(f"sensor {sensor.class_name()}: participating media are not supported by the BBH "
                             "integrators")
    return pieces
