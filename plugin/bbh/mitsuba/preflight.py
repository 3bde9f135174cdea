"""Checks made before `mi.render`, where Mitsuba would crash or the machine run out of memory:
sample counts (a count of 0 kills the process with SIGFPE inside Mitsuba), seeds, and the
memory one wavefront of width x height x spp samples needs."""
from __future__ import annotations

from ..resources import MEMORY_HEADROOM, available_memory, gib  # tests patch available_memory here

# Peak memory per sample of one wavefront (bytes), measured with VmHWM on llvm_ad_rgb renders
# of scenes/icosahedron.xml: bbh_path 381 (256^2 x 16 spp) and 366 (512^2 x 16), rounded up;
# Mitsuba's native path (one megakernel, no wavefront arrays) 8.2, doubled. bbh_* integrators
# keep every sample's rays, hits and path state as Dr.Jit arrays between bounces.
BYTES_PER_SAMPLE = {"bbh": 400, "native": 16}
# Per pixel, whatever the sample count: the film's accumulators and the image copies (float32).
BYTES_PER_PIXEL = 64
MAX_SEED = 2**32 - 1  # Mitsuba's seeds are 32-bit


def check_spp(spp, name: str = "--spp") -> None:
    if spp is None:
        return
    if isinstance(spp, bool) or int(spp) != spp or int(spp) < 1:
        raise ValueError(f"{name} must be a whole number of at least 1, got {spp}")


def check_seed(seed, name: str = "--seed") -> None:
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"{name} must be a whole number between 0 and {MAX_SEED}, got {seed}")


def check_render_settings(spp, seed, res, names=("--spp", "--seed", "--res")) -> None:
    """A render's sample count, seed and film width (None: the scene's), as render_file and
    `bbh render` take them; `names`: what the messages call the three."""
    spp_name, seed_name, res_name = names
    check_spp(spp, spp_name)
    check_seed(seed, seed_name)
    if res is not None and int(res) < 1:
        raise ValueError(f"{res_name} must be at least 1, got {res}")


def render_passes(width: int, height: int, spp: int, integrator: str, available: int | None) -> list[int]:
    """Samples per pass so that each pass's wavefront fits in `available` bytes; one pass when
    it fits. Raises ValueError (with the estimate and what is available) when even one sample
    per pixel does not fit."""
    per = BYTES_PER_SAMPLE["bbh" if integrator.startswith("bbh_") else "native"]
    pixels = width * height
    need = pixels * (spp * per + BYTES_PER_PIXEL)
    if available is None or need <= MEMORY_HEADROOM * available:
        return [spp]
    per_pass = int((MEMORY_HEADROOM * available - pixels * BYTES_PER_PIXEL) // (pixels * per))
    if per_pass < 1:
        raise ValueError(
            f"a {width}x{height} render needs about {gib(pixels * (per + BYTES_PER_PIXEL))} at 1 sample per pixel "
            f"({gib(need)} for {spp} spp in one pass; {integrator}, ~{per} bytes per sample) but only "
            f"{gib(available)} of memory is available: use a smaller --res")
    full, rest = divmod(spp, per_pass)
    return [per_pass] * full + ([rest] if rest else [])


def check_render_size(sensor, spp, integrator: str) -> list[int]:
    """The samples per pass of a render of this sensor (spp None: its sampler's count)."""
    count = int(spp) if spp is not None else int(sensor.sampler().sample_count())
    if count < 1:
        raise ValueError(f"the scene's sampler has sample_count {count} (is $spp set to 0?): at least 1 sample "
                         "per pixel is needed")
    w, h = (int(x) for x in sensor.film().crop_size())
    if w < 1 or h < 1:
        raise ValueError(f"the scene's film is {w}x{h} pixels (is $res set to 0?): at least 1x1 is needed")
    return render_passes(w, h, count, integrator, available_memory())
