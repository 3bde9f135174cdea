<scene version="3.0.0">
    <!-- The Stanford bunny on a floor under a rectangular area light. -->
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="6"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world">
            <lookat origin="0, 1.4, 4.5" target="0, 0.75, 0" up="0, 1, 0"/>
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
            <translate x="0.17" y="-0.329" z="0"/>  <!-- resting 1e-3 above the floor -->
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.75, 0.7, 0.6"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="4"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.4, 0.4, 0.45"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.6"/>
            <rotate x="1" angle="90"/>
            <translate x="0.5" y="3" z="0.8"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="20, 19, 17"/>
        </emitter>
    </shape>
</scene>
