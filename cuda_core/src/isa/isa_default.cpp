// The default build (the compiler's baseline flags: SSE2 on x86-64 for the 4-wide traversal)
// of the core's traversals, every one of them: what the default ISA runs, and what the AVX
// ISAs fall back to for the traversals they leave out (see isa_impl.inc and cpu_isa.h).
#define BBH_ISA_NS bbh_default
#define BBH_ISA_SUFFIX default
#define BBH_ISA_ALL_TRAVERSALS 1
#include "isa_impl.inc"
