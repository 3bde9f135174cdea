"""Loading an XML scene through Mitsuba's own parser, edited before it is instantiated:

- `wrap_meshes`: every mesh shape becomes a `bbh` shape (the C++ plugin) wrapping it, with the
  mesh's BSDF, area emitter and media moved onto the `bbh` shape, so that whatever integrator the
  scene names traces its meshes through the BBH. Built-in rectangles and cubes sharing a BSDF
  (and carrying nothing else) go into one `bbh` shape, as Mitsuba's own mesh merging would put
  them into one Embree geometry. The scene's own `<shape type="bbh">` are kept as written
  (their nested meshes, parameters and BSDFs untouched).
- `group_wrappers`: the bbh shapes a scene's meshes became are traced through one BBH over all
  their triangles (a group, plugin/mitsuba_cpp/bbh_group.h), so that Embree calls back once per
  ray where it would enter every mesh's box; each keeps its BSDF, emitter, media and keys. In a
  scene of nothing but the wrapped meshes (llvm variants) the group then is the scene's only
  traced geometry and its rays skip Embree altogether (the scene route,
  plugin/mitsuba_cpp/scene_route.h): the group always forms. Elsewhere it forms only where the
  meshes' boxes overlap enough for that to pay (grouping "auto").
- film size and sample count overrides that work on every scene, not only on scenes that size
  their film with `$res`.

Relative paths resolve against the scene's folder, as with `mi.load_file`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .. import _core

# Mitsuba's shape plugins that instantiate a Mesh.
MESH_PLUGINS = frozenset({"ply", "obj", "serialized", "rectangle", "cube"})
# Meshes with the same attribute layout (positions, normals, uv), safe to merge into one; they
# are also Mitsuba's built-in tiny meshes (2 and 12 triangles), which `keep_builtin` leaves to
# Embree's own triangles (a callback per tiny shape costs more than it saves).
MERGEABLE_PLUGINS = frozenset({"rectangle", "cube"})
# The bbh shape's own parameters: the table the plugin reads them by (kMeshAccelParams in
# cuda_core/src/mesh_accel.h).
BBH_SHAPE_PARAMS = tuple(_core.bbh_shape_params)


@dataclass
class SceneEdits:
    """What was changed before instantiation (for the CLI's parts table)."""
    wrapped: list = field(default_factory=list)   # (bbh shape id, [mesh ids])
    native_shapes: list = field(default_factory=list)  # plugin names of shapes left to Mitsuba
    own_bbh: list = field(default_factory=list)   # ids of the scene's own <shape type="bbh">, kept as written
    grouped: int = 0                              # bbh shapes traced through one group BBH
    apart: int = 0                                # put in a group that found them better traced apart
    film: tuple | None = None                     # (width, height) after overrides
    spp: int | None = None

    @property
    def mesh_count(self) -> int:
        return sum(len(m) for _, m in self.wrapped)


def _refs(props, mi):
    for key in props.keys():
        value = props[key]
        if isinstance(value, mi.Properties.ResolvedReference):
            yield key, value.index()


def _parents(nodes, mi) -> dict:
    """child index -> [(parent index, property name)]."""
    parents = {}
    for i, node in enumerate(nodes):
        for key, child in _refs(node.props, mi):
            parents.setdefault(child, []).append((i, key))
    return parents


def wrap_meshes(mi, state, shape_params: dict, keep_builtin: bool = False, group: bool = True,
                scene_route: bool = False) -> SceneEdits:
    """Rewrites the resolved parser state in place (after transform_all, before instantiate).
    keep_builtin: rectangles and cubes stay Mitsuba's own meshes. group: the scene's wrappers
    are traced through one group BBH (group_wrappers). scene_route: the variant can take the
    scene route (llvm), which a scene of wrapped meshes alone then takes through its group."""
    nodes = state.nodes
    parents = _parents(nodes, mi)
    moved_types = (mi.ObjectType.BSDF, mi.ObjectType.Emitter, mi.ObjectType.Medium)
    edits = SceneEdits()
    groups = {}  # (parent, bsdf index) -> (bbh node index, its mesh ids), for mergeable meshes
    scene_wrappers = {}  # scene node index -> the wrappers it holds directly
    other_geometry = False  # shapes the wrappers' group cannot trace: Embree's top level joins them
    for i in range(len(nodes)):
        node = nodes[i]
        if node.type != mi.ObjectType.Shape:
            continue
        plugin = node.props.plugin_name()
        if plugin == "bbh":
            other_geometry = True
            continue  # the scene's own bbh shape (own_bbh_shapes): kept as written
        if plugin not in MESH_PLUGINS or (keep_builtin and plugin in MERGEABLE_PLUGINS):
            if plugin not in ("shapegroup", "instance", "bbh"):
                edits.native_shapes.append(plugin)
            other_geometry = True
            continue
        owners = [(p, k) for p, k in parents.get(i, []) if nodes[p].type in (mi.ObjectType.Scene, mi.ObjectType.Shape)]
        if len(owners) != 1:
            other_geometry = True
            continue  # referenced from several places (or none): leave it to Mitsuba
        if nodes[owners[0][0]].props.plugin_name() == "bbh":
            other_geometry = True
            continue  # the mesh of the scene's own bbh shape: that shape is kept as it is
        parent, key = owners[0]
        mesh_props = node.props
        moved = [(k, c) for k, c in _refs(mesh_props, mi) if nodes[c].type in moved_types]
        bsdfs = [c for k, c in moved if nodes[c].type == mi.ObjectType.BSDF]
        mergeable = plugin in MERGEABLE_PLUGINS and len(moved) == len(bsdfs) == 1
        group_key = (parent, bsdfs[0]) if mergeable else None
        mesh_id = mesh_props.id() or f"{plugin}_{i}"
        if group_key in groups:
            target, members = groups[group_key]
            nodes[target].props[f"_mesh_{i}"] = mi.Properties.ResolvedReference(i)
            del nodes[parent].props[key]
            members.append(mesh_id)
            continue
        wrapper = mi.parser.SceneNode()
        wrapper.type = mi.ObjectType.Shape
        wrapper.file_index, wrapper.offset = node.file_index, node.offset
        props = mi.Properties("bbh")
        props.set_id(mesh_id)
        for name, value in shape_params.items():
            props[name] = value
        for k, c in moved:
            props[k] = mi.Properties.ResolvedReference(c)
            if not mergeable:  # Mesh::merge wants its parts to share one BSDF object
                del mesh_props[k]
        mesh_props.set_id(f"{mesh_id}.mesh")
        node.props = mesh_props
        props[f"_mesh_{i}"] = mi.Properties.ResolvedReference(i)
        wrapper.props = props
        nodes.append(wrapper)
        new_index = len(nodes) - 1
        parent_props = nodes[parent].props
        parent_props[key] = mi.Properties.ResolvedReference(new_index)
        nodes[parent].props = parent_props
        members = [mesh_id]
        if group_key is not None:
            groups[group_key] = (new_index, members)
        edits.wrapped.append((mesh_id, members))
        if nodes[parent].type == mi.ObjectType.Scene:
            scene_wrappers.setdefault(parent, []).append(new_index)
        else:
            other_geometry = True  # inside a shapegroup: instanced
    if group:
        grouping = group_grouping(scene_route and not other_geometry and len(scene_wrappers) == 1)
        for scene, wrappers in scene_wrappers.items():
            edits.grouped += group_wrappers(mi, nodes, scene, wrappers, shape_params, grouping)
    return edits


def group_grouping(routed: bool) -> str:
    """The group's grouping: "always" where the group will be the scene's only traced geometry
    on the scene route (no callback per box entered, so one tree over all the meshes always
    pays), else "auto" (bbh_group.h)."""
    return "always" if routed else "auto"


# The group's id: its shape has no keys of its own (mi.traverse lists the members').
GROUP_ID = "_bbh_group"


def group_traces(shape) -> bool:
    """Whether a shape is a group that traces its members (not one that left each to trace
    itself: bbh_group.h, grouping)."""
    return shape.class_name() == "BBHGroup" and shape.primitive_count() > 0


def takes_scene_route(scene) -> bool:
    """Whether a loaded scene's rays go straight to its one bbh shape's BBH, past Embree (the
    scene route, plugin/mitsuba_cpp/scene_route.h; the shape's str() says so)."""
    return any("scene route = taken" in str(s) for s in scene.shapes() if s.class_name() in ("BBHShape", "BBHGroup"))


def group_wrappers(mi, nodes, scene: int, wrappers: list, shape_params: dict, grouping: str = "auto") -> int:
    """Adds to the scene node one bbh shape grouping `wrappers` (bbh shape nodes it holds), which
    then report no primitive to Embree (group_member): the group traces their triangles, if
    their boxes overlap enough for that to pay (grouping "auto", bbh_group.h), and otherwise
    leaves each to trace itself (SceneEdits.apart, set after instantiation). Inside shape groups
    (instancing) and for a lone wrapper nothing changes. Returns the wrappers put in the group."""
    if len(wrappers) < 2:
        return 0
    group = mi.parser.SceneNode()
    group.type = mi.ObjectType.Shape
    group.file_index, group.offset = nodes[wrappers[0]].file_index, nodes[wrappers[0]].offset
    props = mi.Properties("bbh")
    props.set_id(GROUP_ID)
    for name, value in shape_params.items():
        props[name] = value
    props["grouping"] = grouping
    for w in wrappers:
        member = nodes[w].props
        member["group_member"] = True
        nodes[w].props = member
        props[f"_member_{w}"] = mi.Properties.ResolvedReference(w)
    group.props = props
    nodes.append(group)
    scene_props = nodes[scene].props
    scene_props[GROUP_ID] = mi.Properties.ResolvedReference(len(nodes) - 1)
    nodes[scene].props = scene_props
    return len(wrappers)


def own_bbh_shapes(mi, state) -> list:
    """Ids of the scene's own <shape type="bbh"> (anonymous ones by their node index)."""
    return [node.props.id() or f"bbh_{i}" for i, node in enumerate(state.nodes)
            if node.type == mi.ObjectType.Shape and node.props.plugin_name() == "bbh"]


def _override_film(mi, state, res) -> tuple | None:
    """res: None, an int (width; height keeps the film's aspect ratio) or (width, height)."""
    size = None
    for node in state.nodes:
        if node.type != mi.ObjectType.Film:
            continue
        props = node.props
        w, h = int(props.get("width", 768)), int(props.get("height", 576))
        if res is not None:
            if isinstance(res, (tuple, list)):
                w, h = int(res[0]), int(res[1])
            else:
                w, h = int(res), max(1, round(int(res) * h / w))
            props["width"], props["height"] = w, h
            node.props = props
        size = (w, h)
    return size


def _override_spp(mi, state, spp) -> int | None:
    count = None
    for node in state.nodes:
        if node.type != mi.ObjectType.Sampler:
            continue
        props = node.props
        if spp is not None:
            props["sample_count"] = int(spp)
            node.props = props
        count = int(props.get("sample_count", 4))
    return count


def load_scene_edited(mi, path, variant: str, defines: dict | None = None, res=None, spp=None,
                      bbh_shapes: dict | None = None, keep_builtin: bool = False, search_paths=(),
                      group_meshes: bool = True):
    """Parses, edits and instantiates an XML scene. bbh_shapes: None keeps Mitsuba's meshes (and
    Mitsuba's mesh merging); a dict of bbh shape parameters wraps every mesh (but rectangles and
    cubes with keep_builtin), traced through one group BBH unless group_meshes is False.
    search_paths: folders put on the file resolver after the scene's. Returns (scene, SceneEdits)."""
    path = Path(path)
    config = mi.parser.ParserConfig(variant)
    # The resolver is set before parsing: <include>d files are looked up through it too.
    previous = mi.file_resolver()
    resolver = mi.FileResolver(previous)
    resolver.prepend(str(path.resolve().parent))
    for folder in search_paths:
        resolver.append(str(Path(folder).resolve()))
    mi.set_file_resolver(resolver)
    try:
        return _parse_edit_instantiate(mi, path, config, defines, res, spp, bbh_shapes, keep_builtin, group_meshes)
    finally:
        mi.set_file_resolver(previous)


def _parse_edit_instantiate(mi, path, config, defines, res, spp, bbh_shapes, keep_builtin, group_meshes):
    if bbh_shapes is not None:
        config.merge_meshes = False  # one bbh shape per mesh (or group), built below
    state = mi.parser.parse_file(config, str(path), **{k: str(v) for k, v in (defines or {}).items()})
    edits = SceneEdits()
    edits.film = _override_film(mi, state, res)
    edits.spp = _override_spp(mi, state, spp)
    mi.parser.transform_all(config, state)
    edits.own_bbh = own_bbh_shapes(mi, state)  # before the wrappers join them
    if bbh_shapes is not None:
        routable = config.variant.startswith("llvm_") and bool(bbh_shapes.get("scene_route", True))
        wrapped = wrap_meshes(mi, state, bbh_shapes, keep_builtin, group=group_meshes, scene_route=routable)
        edits.wrapped, edits.native_shapes, edits.grouped = wrapped.wrapped, wrapped.native_shapes, wrapped.grouped
    # instantiate() does not add the scene's folder to the resolver as load_file does: the caller did.
    scene = mi.parser.instantiate(config, state)
    if edits.grouped and not any(s.id() == GROUP_ID and group_traces(s) for s in scene.shapes()):
        edits.apart, edits.grouped = edits.grouped, 0  # the group traces nothing (bbh_group.h: grouping)
    return scene, edits
