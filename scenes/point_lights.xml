<scene version="3.0.0">
    <!-- Suzanne and the icosahedron lit only by delta lights: two point lights and a spot light
         (no emitting shape: next-event estimation carries all the light). -->
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="5"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world">
            <lookat origin="0, 2.5, 6.5" target="0, 0.9, 0" up="0, 1, 0"/>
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

    <shape type="obj" id="suzanne">
        <string name="filename" value="meshes/suzanne.obj"/>
        <transform name="to_world">
            <rotate y="1" angle="25"/>
            <translate x="-1.1" y="1.0" z="0"/>
        </transform>
        <bsdf type="plastic">
            <rgb name="diffuse_reflectance" value="0.2, 0.4, 0.75"/>
        </bsdf>
    </shape>

    <shape type="ply" id="icosahedron">
        <string name="filename" value="assets/icosahedron.ply"/>
        <boolean name="face_normals" value="true"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="1.4" y="0.8" z="0.3"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.8, 0.8"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="6"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.5, 0.5"/>
        </bsdf>
    </shape>

    <emitter type="point">
        <point name="position" x="-2.5" y="4" z="3"/>
        <rgb name="intensity" value="40, 36, 30"/>
    </emitter>
    <emitter type="point">
        <point name="position" x="3" y="2.5" z="2"/>
        <rgb name="intensity" value="10, 12, 18"/>
    </emitter>
    <emitter type="spot">
        <transform name="to_world">
            <lookat origin="0, 5, 1" target="0.3, 0, 0" up="0, 0, 1"/>
        </transform>
        <rgb name="intensity" value="60, 60, 60"/>
        <float name="cutoff_angle" value="25"/>
    </emitter>
</scene>
