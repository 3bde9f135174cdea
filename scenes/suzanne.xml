<scene version="3.0.0">
    <!-- Blender's Suzanne (rough plastic) on a floor under a rectangular area light. -->
    <default name="spp" value="64"/>
    <default name="res" value="256"/>
    <default name="max_depth" value="6"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.8, 5.5" target="0, 1, 0" up="0, 1, 0"/>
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
            <translate x="0" y="1.0" z="0"/>
        </transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.7, 0.35, 0.1"/>
            <float name="alpha" value="0.15"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="5"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.45, 0.45, 0.45"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.8"/>
            <rotate x="1" angle="90"/>
            <translate x="-1" y="4" z="2"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="25, 24, 22"/>
        </emitter>
    </shape>
</scene>
