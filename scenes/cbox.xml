<scene version="3.0.0">
    <!-- A Cornell box holding the Stanford bunny (diffuse), an analytic glass sphere and a mirror
         panel, lit by a rectangular area light under the ceiling. The benchmark scene. -->
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="8"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="39.3077"/>
        <transform name="to_world">
            <lookat origin="0, 0, 4.1" target="0, 0, 0" up="0, 1, 0"/>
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

    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="0.885809, 0.698859, 0.666422"/>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="0.570068, 0.0430135, 0.0443706"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <rgb name="reflectance" value="0.105421, 0.37798, 0.076425"/>
    </bsdf>

    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="0.23" y="0.19" z="1"/>
            <rotate x="1" angle="90"/>
            <translate x="0" y="0.99" z="0.01"/>
        </transform>
        <ref id="white"/>
        <emitter type="area">
            <rgb name="radiance" value="18.387, 13.9873, 6.75357"/>
        </emitter>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <translate y="-1"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="ceiling">
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <translate y="1"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="back">
        <transform name="to_world">
            <translate z="-1"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="green_wall">
        <transform name="to_world">
            <rotate y="1" angle="-90"/>
            <translate x="1"/>
        </transform>
        <ref id="green"/>
    </shape>
    <shape type="rectangle" id="red_wall">
        <transform name="to_world">
            <rotate y="1" angle="90"/>
            <translate x="-1"/>
        </transform>
        <ref id="red"/>
    </shape>

    <shape type="ply" id="bunny">
        <string name="filename" value="meshes/bunny.ply"/>
        <!-- bun_zipper.ply winds its faces inward (90 % of face normals point in) -->
        <boolean name="flip_normals" value="true"/>
        <transform name="to_world">
            <scale value="6"/>
            <rotate y="1" angle="20"/>
            <translate x="-0.35" y="-1.197" z="-0.25"/>  <!-- resting 1e-3 above the floor: no coincident surfaces -->
        </transform>
        <ref id="white"/>
    </shape>

    <shape type="sphere" id="glass_sphere">
        <point name="center" x="0.42" y="-0.68" z="0.35"/>
        <float name="radius" value="0.32"/>
        <bsdf type="dielectric">
            <float name="int_ior" value="1.5"/>
        </bsdf>
    </shape>

    <shape type="cube" id="mirror">
        <transform name="to_world">
            <scale x="0.3" y="0.55" z="0.02"/>
            <rotate y="1" angle="-30"/>
            <translate x="0.5" y="-0.45" z="-0.55"/>
        </transform>
        <bsdf type="conductor"/>
    </shape>
</scene>
