<scene version="3.0.0">
    <!-- The bunny and a rough-plastic icosahedron on a floor, lit by an environment map
         (scenes/assets/sky.exr, procedural, from scripts/make_scene_assets.py) and a directional sun. -->
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="5"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.5, 5" target="0, 0.7, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <!-- box: each pixel is the mean of its own samples (bbh_cost's per-pixel means; a path
                 on which the tracers disagree changes one pixel, not its neighbours) -->
            <rfilter type="box"/>
        </film>
    </sensor>

    <shape type="ply" id="bunny">
        <string name="filename" value="meshes/bunny.ply"/>
        <!-- bun_zipper.ply winds its faces inward (90 % of face normals point in) -->
        <boolean name="flip_normals" value="true"/>
        <transform name="to_world">
            <scale value="10"/>
            <translate x="-0.5" y="-0.329" z="0"/>  <!-- resting 1e-3 above the floor -->
        </transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.6, 0.6, 0.55"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>

    <shape type="ply" id="icosahedron">
        <string name="filename" value="assets/icosahedron.ply"/>
        <boolean name="face_normals" value="true"/>
        <transform name="to_world">
            <scale value="0.5"/>
            <translate x="1.1" y="0.5" z="0.4"/>
        </transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.1, 0.5, 0.2"/>
            <float name="alpha" value="0.1"/>
        </bsdf>
    </shape>

    <shape type="disk" id="floor">
        <transform name="to_world">
            <scale value="4"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.45, 0.4"/>
        </bsdf>
    </shape>

    <emitter type="envmap">
        <string name="filename" value="assets/sky.exr"/>
        <float name="scale" value="0.8"/>
    </emitter>
    <emitter type="directional">
        <vector name="direction" x="-0.5" y="-1" z="-0.3"/>
        <rgb name="irradiance" value="2, 1.9, 1.7"/>
    </emitter>
</scene>
