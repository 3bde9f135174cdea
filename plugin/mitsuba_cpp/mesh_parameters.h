// The wrapped mesh's own parameters as a bbh shape exposes them through mi.traverse: whatever
// Mesh::traverse puts (vertex_positions, faces, vertex_normals, vertex_texcoords, its mesh
// attributes), under the bbh shape's id, so that a script written for a mesh with that id
// finds the same keys. Part of the bbh shape plugin: compiled with the wheel's ABI flags.
#pragma once
#include <string>
#include <string_view>
#include <vector>

#include <mitsuba/core/object.h>

namespace mitsuba {

// Mesh::traverse puts these through Shape::traverse too; the bbh shape's own copies are the
// ones Mitsuba reads (silhouette sampling looks at the scene's shape, not the nested mesh).
inline bool is_shape_level_name(std::string_view name) { return name == "silhouette_sampling_weight"; }

// Forwards the mesh's values to the callback the bbh shape was given (which prefixes them with
// the bbh shape's id and records the bbh shape as their owner, so edits reach its
// parameters_changed), and drops its objects: the mesh's BSDF, emitter and media are not the
// ones the scene uses. Without an outer callback it only lists the names.
class MeshParameters final : public TraversalCallback {
public:
    explicit MeshParameters(TraversalCallback *outer = nullptr) : m_outer(outer) {}
    const std::vector<std::string> &names() const { return m_names; }

protected:
    void put_value(std::string_view name, void *value, uint32_t flags, const std::type_info &type) override {
        if (is_shape_level_name(name))
            return;
        m_names.emplace_back(name);
        if (m_outer)
            (m_outer->*Access::put_value_fn())(name, value, flags, type);
    }
    void put_object(std::string_view, Object *, uint32_t) override {}

private:
    // TraversalCallback::put_value is protected: a pointer to it, formed through a class that
    // derives from it without overriding it, may be applied to another callback.
    struct Access : TraversalCallback {
        using PutValue = void (TraversalCallback::*)(std::string_view, void *, uint32_t, const std::type_info &);
        static PutValue put_value_fn() { return &Access::put_value; }
    };

    TraversalCallback *m_outer;
    std::vector<std::string> m_names;
};

}  // namespace mitsuba
